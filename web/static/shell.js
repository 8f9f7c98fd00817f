// The shell the five service pages share (Courier kiosk, receiver, tablet; Virgil guide, wide screen), written
// once here instead of in each page's HTML: the token form that common.js shows (#token-form, #token-hint,
// #token-input) and the connection banners the pages' scripts fill (#conn on the Courier pages; #lost and #error
// on the Virgil pages). courier.js (which the three Courier apps import) calls courierShell(), the Virgil pages'
// scripts guideShell() / screenShell(), before anything looks them up by id.
// Everything is hidden until a script shows it, so the page looks the same before and after they are put in.
import { el } from "./common.js";

/** The token form, hidden: common.js' boot() and askToken() find it by id (askToken writes the hint). */
function tokenForm(placeholder, className = "token-form") {
  const form = el("form", "", { id: "token-form", className });
  form.hidden = true;
  form.append(
    el("label", "Enter an API token to connect.", { for: "token-input", id: "token-hint" }),
    el("input", "", { id: "token-input", type: "password", placeholder, autocomplete: "off" }),
    el("button", "Connect", { type: "submit" }),
  );
  return form;
}

/** A hidden alert banner `<div id role="alert" data-testid>`. */
function banner(id, className, testid, text = "") {
  const div = el("div", text, { id, className, role: "alert", "data-testid": testid });
  div.hidden = true;
  return div;
}

/**
 * The Courier pages (`header.c-head`): the token form at the end of the header, the connection banner `#conn`
 * (courier.js' showConnection writes "Connection lost — reconnecting…") right after it.
 */
export function courierShell() {
  const head = document.querySelector("header.c-head");
  head.append(tokenForm("service token (cn_…)"));
  head.after(banner("conn", "conn", "conn", "Connecting to the service…"));
}

/**
 * The Virgil guide (`header.vg-head`): the token form at the end of the header; after it, "connection lost"
 * `#lost` (virgil-common.js' Links) and the dismissable error `#error` (`#error-text`, `#error-close`).
 */
export function guideShell() {
  const head = document.querySelector("header.vg-head");
  head.append(tokenForm("API token (cn_…)"));
  const error = banner("error", "vg-error", "error");
  error.append(el("span", "", { id: "error-text" }),
               el("button", "OK", { id: "error-close", type: "button", "aria-label": "Dismiss the message" }));
  head.after(banner("lost", "vg-lost", "connection-lost"), error);
}

/**
 * The Virgil wide screen: the token form first in the page (fixed on top), "connection lost" `#lost` and the
 * error line `#error` last (fixed over the video).
 */
export function screenShell() {
  document.body.prepend(tokenForm("API token (cn_…)", "token-form vs-token"));
  document.body.append(banner("lost", "vs-lost", "connection-lost"), banner("error", "vs-error", "error"));
}
