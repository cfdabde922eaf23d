// The heads-up display: a small text overlay in the page corner with frame
// rate, impostors drawn and received, bandwidth, the server's pending jobs,
// whether the view has settled, and the connection state or close reason.

export interface HudState {
  fps: number;
  drawn: number;
  cached: number;
  receivedPerSec: number;
  bytesPerSec: number;
  jobsPending: number | undefined;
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

  update(s: HudState): void {
    const lines = [
      `${s.fps.toFixed(0)} fps  ${s.mode}`,
      `impostors ${s.drawn} shown / ${s.cached} held`,
      `received ${s.receivedPerSec.toFixed(0)}/s  ${formatBytes(s.bytesPerSec)}/s`,
      `jobs pending ${s.jobsPending ?? "-"}  settled ${s.settled ? "yes" : "no"}`,
      s.connection,
    ];
    if (s.error) lines.push(s.error);
    const text = lines.join("\n");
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
