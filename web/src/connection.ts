import { decodeBinary, decodeBinarySync, type AckMsg, type MeshData, type PoolUpdate, type TextMsg } from "./protocol";

export interface ConnectionHandlers {
  onText(m: TextMsg): void;
  onBinary(m: MeshData | PoolUpdate, receivedAt: number): void;
  onState(connected: boolean): void;
}

/** The WebSocket to the studio server; reconnects by itself with a growing delay. */
export class Connection {
  private ws: WebSocket | null = null;
  private seq = 0;
  private waiting = new Map<number, (a: AckMsg) => void>();
  private delay = 250;
  private binary: Promise<void> = Promise.resolve();
  /** Binary messages waiting in `binary` (later ones queue behind them, in order). */
  private queued = 0;
  connected = false;

  constructor(private readonly url: string, private readonly h: ConnectionHandlers) {
    this.open();
  }

  private open(): void {
    const ws = new WebSocket(this.url);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      this.connected = true;
      this.delay = 250;
      this.h.onState(true);
    };
    ws.onmessage = (ev: MessageEvent) => {
      const t = performance.now();
      if (typeof ev.data === "string") {
        const m = JSON.parse(ev.data) as TextMsg;
        if (m.type === "ack") {
          const f = this.waiting.get(m.seq);
          this.waiting.delete(m.seq);
          f?.(m);
        }
        this.h.onText(m);
      } else {
        // An uncompressed message with none queued is applied now; decoding may otherwise be
        // asynchronous (inflate): keep the messages in order.
        const buf = ev.data as ArrayBuffer;
        if (this.queued === 0) {
          let m: MeshData | PoolUpdate | null;
          try {
            m = decodeBinarySync(buf);
          } catch (e) {
            console.error("bad binary message", e);
            return;
          }
          if (m) {
            this.h.onBinary(m, t);
            return;
          }
        }
        this.queued++;
        this.binary = this.binary
          .then(() => decodeBinary(buf))
          .then((m) => this.h.onBinary(m, t))
          .catch((e: unknown) => console.error("bad binary message", e))
          .finally(() => this.queued--);
      }
    };
    ws.onclose = () => {
      this.connected = false;
      this.h.onState(false);
      for (const f of this.waiting.values()) f({ type: "ack", seq: -1, ok: false, error: "disconnected" });
      this.waiting.clear();
      setTimeout(() => this.open(), this.delay);
      this.delay = Math.min(this.delay * 2, 2000);
    };
  }

  /** Closes the socket now (it reopens by itself): used after a model switch. */
  reconnect(): void {
    this.ws?.close();
  }

  /** Sends a request that needs no answer to wait for (its ack still arrives); false when not connected. */
  post(body: Record<string, unknown>): number | null {
    if (!this.ws || this.ws.readyState !== WebSocket.OPEN) return null;
    const seq = ++this.seq;
    this.ws.send(JSON.stringify({ ...body, seq }));
    return seq;
  }

  /** Sends a request; resolves with its ack. Returns the seq used. */
  request(body: Record<string, unknown>): { seq: number; ack: Promise<AckMsg> } {
    const seq = ++this.seq;
    const ack = new Promise<AckMsg>((resolve) => {
      if (!this.ws || this.ws.readyState !== WebSocket.OPEN) {
        resolve({ type: "ack", seq, ok: false, error: "not connected" });
        return;
      }
      this.waiting.set(seq, resolve);
      this.ws.send(JSON.stringify({ ...body, seq }));
    });
    return { seq, ack };
  }
}
