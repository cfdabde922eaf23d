// Entry point: reads the URL parameters (params.ts); without a token, shows
// where to find one. Otherwise starts the client (viewer.ts: controls ->
// network worker -> impostor cache -> compositor, every animation frame) and
// puts its test hooks on window.trompe (test-hooks.ts).
import { showNotice } from "./hud";
import { readParams } from "./params";
import { installHooks, installIdleHooks } from "./test-hooks";
import { Viewer } from "./viewer";

function start(): void {
  const params = readParams(location.search);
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
