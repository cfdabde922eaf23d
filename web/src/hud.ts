// The heads-up display: a small text overlay in the page corner with frame
// rate, motion blur samples (and the blur's on/off toggle), impostors drawn,
// held and skipped outside the view, crossfades, bandwidth, and the server's
// Stats (reuse, lifetimes against eq. 4, work skipped or predicted, objects
// occlusion culling hid), whether
// the view has settled, and the connection.

/** The Stats fields the HUD shows (a subset of the generated Stats message). */
export interface ServerStatsLike {
  jobsPending: number;
  objectsVisible: number;
  impostorsValid: number;
  jobsSuperseded: bigint;
  objectsCulled: bigint;
  jobsCancelled: bigint;
  jobsRequested: bigint;
  meanLifetimeS: number;
  meanExpectedLifetimeS: number;
  jobsPredicted: bigint;
  impostorsEmpty: bigint;
  /** Of objectsCulled, those in view but hidden by terrain or buildings. */
  objectsOccluded: bigint;
  /** Updates dropped for a client that read too slowly, and asked for again. */
  updatesUndelivered: bigint;
}

export interface HudState {
  fps: number;
  drawn: number;
  /** Quads outside the view this frame, not drawn. */
  skipped: number;
  cached: number;
  /** Crossfades running; fadeMs 0 means crossfading is off. */
  fading: number;
  fadeMs: number;
  /** Motion blur samples of the last frame (0: still); undefined when the blur is off. */
  blur?: number;
  receivedPerSec: number;
  bytesPerSec: number;
  /** Near-field ground patches received (each draws a tile with no parallax). */
  groundPatches: number;
  jobsPending: number | undefined;
  server?: ServerStatsLike;
  settled: boolean;
  connection: string;
  mode: string;
  error?: string;
}

function formatBytes(n: number): string {
  if (n >= 1e6) return `${(n / 1e6).toFixed(1)} MB`;
  if (n >= 1e3) return `${(n / 1e3).toFixed(1)} kB`;
  return `${Math.round(n)} B`;
}

/** Seconds, short: "-" where the server has nothing to report yet (0 or not finite). */
export function formatSeconds(s: number): string {
  if (!Number.isFinite(s) || s <= 0) return "-";
  if (s >= 100) return `${s.toFixed(0)} s`;
  if (s >= 10) return `${s.toFixed(1)} s`;
  return `${s.toFixed(2)} s`;
}

/** The HUD's lines, kept separate from the DOM so they can be checked. */
export function hudLines(s: HudState): string[] {
  const fade = s.fadeMs > 0 ? `fading ${s.fading}` : "fade off";
  const blur = s.blur === undefined ? "blur off" : s.blur > 0 ? `blur ${s.blur}` : "blur still";
  const lines = [
    `${s.fps.toFixed(0)} fps  ${s.mode}  ${blur}`,
    `impostors ${s.drawn} shown / ${s.cached} held, ${s.skipped} off view  ${fade}`,
    `received ${s.receivedPerSec.toFixed(0)}/s  ${formatBytes(s.bytesPerSec)}/s  ground patches ${s.groundPatches}`,
    `jobs pending ${s.jobsPending ?? "-"}  settled ${s.settled ? "yes" : "no"}`,
  ];
  const v = s.server;
  if (v) {
    // Reuse: of the objects the last view needs, how many already had a valid
    // impostor; achieved lifetime of replaced impostors against eq. 4's promise.
    lines.push(
      `reuse ${v.impostorsValid}/${v.objectsVisible} valid  life ${formatSeconds(v.meanLifetimeS)}` +
        ` (eq.4 ${formatSeconds(v.meanExpectedLifetimeS)})`,
      `skipped ${v.objectsCulled} culled  ${v.jobsCancelled} cancelled  ${v.jobsSuperseded} superseded  ${v.impostorsEmpty} empty`,
      `renders ${v.jobsRequested} asked  ${v.jobsPredicted} predicted  ${v.updatesUndelivered} undelivered`,
      `occluded ${v.objectsOccluded} in view behind terrain or buildings`,
    );
  }
  lines.push(s.connection);
  if (s.error) lines.push(s.error);
  return lines;
}

export class Hud {
  private readonly el: HTMLDivElement;
  private last = "";

  constructor(container: HTMLElement) {
    this.el = document.createElement("div");
    this.el.id = "hud";
    Object.assign(this.el.style, {
      position: "fixed",
      top: "6px",
      left: "6px",
      padding: "4px 6px",
      font: "11px/1.35 ui-monospace, monospace",
      color: "#e8e8e8",
      background: "rgba(0, 0, 0, 0.45)",
      borderRadius: "3px",
      whiteSpace: "pre-wrap",
      maxWidth: "calc(100vw - 24px)",
      pointerEvents: "none",
      userSelect: "none",
    } satisfies Partial<CSSStyleDeclaration>);
    container.appendChild(this.el);
  }

  set visible(v: boolean) {
    this.el.style.display = v ? "block" : "none";
  }

  /** A checkbox under the HUD's text (the HUD itself lets pointer events through to the view). */
  addToggle(label: string, checked: boolean, onChange: (on: boolean) => void): HTMLInputElement {
    const box = document.createElement("label");
    Object.assign(box.style, {
      position: "fixed",
      bottom: "6px",
      left: "6px",
      padding: "2px 6px",
      font: "11px ui-monospace, monospace",
      color: "#e8e8e8",
      background: "rgba(0, 0, 0, 0.45)",
      borderRadius: "3px",
      userSelect: "none",
    } satisfies Partial<CSSStyleDeclaration>);
    const input = document.createElement("input");
    input.type = "checkbox";
    input.checked = checked;
    input.addEventListener("change", () => onChange(input.checked));
    box.append(input, ` ${label}`);
    this.el.parentElement?.appendChild(box);
    return input;
  }

  update(s: HudState): void {
    const text = hudLines(s).join("\n");
    if (text !== this.last) {
      this.el.textContent = text;
      this.last = text;
    }
  }
}

/** A full-page notice (e.g. a missing token) in place of the view. */
export function showNotice(container: HTMLElement, title: string, body: string): void {
  const box = document.createElement("div");
  box.id = "notice";
  Object.assign(box.style, {
    position: "fixed",
    inset: "0",
    display: "flex",
    flexDirection: "column",
    alignItems: "center",
    justifyContent: "center",
    font: "15px/1.5 system-ui, sans-serif",
    color: "#eee",
    background: "#111",
    textAlign: "center",
    padding: "2em",
  } satisfies Partial<CSSStyleDeclaration>);
  const h = document.createElement("h1");
  h.textContent = title;
  h.style.fontSize = "1.4em";
  const p = document.createElement("p");
  p.textContent = body;
  p.style.maxWidth = "36em";
  box.append(h, p);
  container.appendChild(box);
}
