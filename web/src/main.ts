// Entry point: reads the URL parameters (params.ts) and takes the token out
// of the address bar (it stays in this tab's sessionStorage, so that a
// reload logs in again); without a token, shows where to find one.
// Otherwise starts the client (viewer.ts: controls ->
// network worker -> impostor cache -> compositor, every animation frame) and
// puts its test hooks on window.trompe (test-hooks.ts).
import { showNotice } from "./hud";
import { readParams, withoutToken } from "./params";
import { installHooks, installIdleHooks } from "./test-hooks";
import { Viewer } from "./viewer";

/** This tab's token, kept across reloads, never in the address bar or on the wire. */
const TOKEN_KEY = "trompe.token";

/** The URL's token, else the one this tab kept; the address bar loses it either way. */
function takeToken(urlToken: string | undefined): string | undefined {
  if (urlToken === undefined) return sessionStorage.getItem(TOKEN_KEY) ?? undefined;
  sessionStorage.setItem(TOKEN_KEY, urlToken);
  history.replaceState(history.state, "", location.pathname + withoutToken(location.search) + location.hash);
  return urlToken;
}

function start(): void {
  const read = readParams(location.search);
  const params = { ...read, token: takeToken(read.token) };
  if (params.token === undefined) {
    showNotice(
      document.body,
      "A token is needed",
      "Open the address that `trompe serve` prints when it starts: it looks like " +
        "http://127.0.0.1:<port>/?token=<token>. The token is in that line of the server's output.",
    );
    installIdleHooks();
    return;
  }
  const viewer = new Viewer(params);
  viewer.start(params.token);
  installHooks(viewer);
}

start();
