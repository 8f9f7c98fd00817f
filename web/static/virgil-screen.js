// Virgil wide screen (thesis §9.3, Fig. 9.12): what the visitors in the cinema room see — the robot's live
// video full screen and, beside it, the multimedia item the guide selects (it switches when the guide selects
// another; cleared, the video alone). `#robot=<id>&token=<service token>`: it only listens (the Virgil
// channel with app=screen, the camera stream, the media files). Reconnects by itself; "connection lost" shown.
import { $, boot, stream } from "/static/common.js";
import { screenShell } from "/static/shell.js";
import { Links, V, enc, followCamera, pickRobot, renderMedia, robotId } from "/static/virgil-common.js";

screenShell();   // the token form, #lost and #error, before anything below looks them up

const rid = robotId();
const links = new Links($("lost"), null, ["screen channel", "camera"]);
let streams = [];
let shown = null;   // media id on the screen
let want = null;    // latest item asked for (the guide may switch while one is loading)

function error(text) { $("error").textContent = text; $("error").hidden = !text; }

async function showItem(item) {
  const id = item ? item.media_id : null;
  want = id;
  if (id === shown) return;
  const box = $("media");
  try {
    if (!item) { box.hidden = true; await renderMedia(box, null); }
    else { await renderMedia(box, item); if (want !== id) return; box.hidden = false; }
    shown = id;
    error("");
  } catch (e) {
    if (e.name !== "AuthError") error(`cannot show ${item ? item.title : "the item"}: ${e.message || e}`);
  }
  $("stage").classList.toggle("vs-with-media", !box.hidden);
  $("stage").dataset.media = shown || "";
}

function onChannel(m) {
  const s = m.session;
  if ((m.type === "snapshot" || m.type === "event") && s && s.screen) showItem(s.screen.media || null);
}

function start() {
  for (const s of streams) s.close();
  streams = [];
  if (!rid) { pickRobot($("pick")); return; }
  document.title = `Virgil — ${rid}`;
  streams.push(stream(`${V}/channel?app=screen&robot_id=${enc(rid)}`, {
    onMessage: onChannel, onState: (live) => links.set("screen channel", live),
    onEnd: (ev) => error(`screen channel: ${ev.reason || `closed (${ev.code})`}`),
  }));
  streams.push(followCamera(rid, $("camera"), { ageEl: $("camera-age"), waitEl: $("camera-wait"),
                                                onState: (live) => links.set("camera", live) }));
}
boot(start);
