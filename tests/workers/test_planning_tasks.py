"""The plan and repair tasks are thin: job id and the plan service's work to the job runner, key back."""

from __future__ import annotations

import inspect

import pytest

from app.navigator.uav.jobs import PlanWork, RepairWork
from app.settings import Settings
from workers import celery_app, planning_tasks


@pytest.fixture
def worker(tmp_path, monkeypatch):
    app = celery_app.worker_app(Settings(data_dir=tmp_path))
    calls = []

    class Runner:
        def run(self, job_id, work):
            calls.append((job_id, work))
            return f"key-{job_id}"

    monkeypatch.setattr(app.resources, "runner", Runner)
    yield app, calls
    app.resources.close()


@pytest.mark.parametrize(
    ("name", "work_type"), [("cloudnav.plan", PlanWork), ("cloudnav.plan_repair", RepairWork)]
)
def test_each_task_hands_its_job_to_the_runner(worker, tmp_path, name, work_type):
    app, calls = worker
    task = app.tasks[name]
    assert task.acks_late and task.reject_on_worker_lost
    assert task.apply(args=["ab" * 16]).get() == f"key-{'ab' * 16}"
    job_id, work = calls[0]
    assert job_id == "ab" * 16 and isinstance(work, work_type) and work.data_dir == tmp_path


@pytest.mark.parametrize("task", [planning_tasks.plan, planning_tasks.repair])
def test_the_task_bodies_are_a_few_lines(task):
    body = inspect.getsource(task.run).split('"""')[-1]
    assert len([line for line in body.splitlines() if line.strip()]) <= 4
