// Live updates from /api/events (Server-Sent Events) with reconnect and resume.
//
//   import { subscribe } from "/js/lib/sse.js";
//   const live = subscribe({ run_id: 3 }, {
//     metrics: (data, id) => chart.append(...), job: (data) => ..., run: (data) => ...,
//   }, { onStatus: (s) => ... /* "connecting" | "live" | "reconnecting" */ });
//   live.close();
//
// The browser resumes by itself with Last-Event-ID after a dropped connection; when it gives
// up (an HTTP error), this module opens a new stream with `since=<last id>`, so no event is
// lost either way. The session cookie authenticates the stream.

const MAX_BACKOFF_MS = 10_000;

export function subscribe(query = {}, handlers = {}, { onStatus = () => {} } = {}) {
  let lastId = null;
  let source = null;
  let closed = false;
  let backoff = 500;
  let timer = null;

  const open = () => {
    const params = new URLSearchParams();
    for (const [k, v] of Object.entries(query)) {
      if (v === undefined || v === null || v === "") continue;
      for (const item of Array.isArray(v) ? v : [v]) params.append(k, String(item));
    }
    if (lastId !== null) params.set("since", lastId);
    onStatus(lastId === null ? "connecting" : "reconnecting");
    source = new EventSource(`/api/events?${params}`);
    source.addEventListener("hello", (ev) => {
      if (lastId === null) lastId = ev.lastEventId || "0";
      backoff = 500;
      onStatus("live");
      handlers.hello?.(JSON.parse(ev.data), ev.lastEventId);
    });
    for (const topic of ["job", "metrics", "run"]) {
      source.addEventListener(topic, (ev) => {
        lastId = ev.lastEventId || lastId;
        const fn = handlers[topic];
        if (fn) fn(JSON.parse(ev.data), Number(ev.lastEventId));
      });
    }
    source.onerror = () => {
      if (closed) return;
      if (source.readyState === EventSource.CLOSED) {
        source.close();
        onStatus("reconnecting");
        timer = setTimeout(open, backoff);
        backoff = Math.min(backoff * 2, MAX_BACKOFF_MS);
      } else {
        onStatus("reconnecting");  // the browser retries by itself, with Last-Event-ID
      }
    };
  };
  open();
  return {
    close() {
      closed = true;
      clearTimeout(timer);
      source?.close();
    },
    get lastId() {
      return lastId;
    },
  };
}
