# One image for every CloudNav process (api, worker, agents, simulators); the command picks the role.
FROM python:3.11-slim
ENV PYTHONUNBUFFERED=1 OPENBLAS_NUM_THREADS=1 PIP_NO_CACHE_DIR=1
WORKDIR /opt/cloudnav
COPY pyproject.toml setup.py README.md ./
COPY app app
COPY workers workers
COPY protocol protocol
COPY agents agents
COPY sim sim
COPY cloudnav cloudnav
COPY web web
COPY data data
# the wheel carries data/ and web/ as cloudnav/data and cloudnav/web (setup.py): no checkout needed at run time
RUN pip install .
EXPOSE 8000 7447
CMD ["cloudnav", "--help"]
