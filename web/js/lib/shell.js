// The page chrome: navigation (plain links), the live-status dot, the "synthetic data" badge,
// sign-out, and the session check every signed-in page starts with.
//
//   import { mountShell, requireSession } from "/js/lib/shell.js";
//   await requireSession();                       // not signed in: goes to the sign-in page
//   const shell = mountShell({ active: "overview", title: "Overview" });
//   shell.main;                                   // the <main> element (page content goes here)
//   shell.setSynthetic(true);                     // the page shows synthetic data
//   shell.setLive("live" | "reconnecting" | "connecting" | "off");
//   shell.notice("Run 3 queued", "ok" | "error" | "info");
//   shell.ready();                                // sets <body data-ready>: the page has loaded

import { api } from "/js/lib/api.js";
import { el } from "/js/lib/format.js";

export const NAV = [
  ["overview", "/overview", "Overview"],
  ["new", "/new", "New"],
  ["compare", "/compare", "Compare"],
  ["human", "/human", "Human vs agent"],
  ["demos", "/demos", "Demos"],
  ["drive", "/drive", "Drive"],
  ["studies", "/studies", "Studies"],
  ["reports", "/reports", "Reports"],
];

/** The signed-in session ({csrf, expires_at}); without one, go to the sign-in page. */
export async function requireSession() {
  try {
    return await api.get("/api/session", null, { quiet401: true });
  } catch (e) {
    if (e.status === 401) {
      location.replace(`/?next=${encodeURIComponent(location.pathname + location.search)}`);
      return new Promise(() => {});  // the page is leaving: never resolve
    }
    throw e;
  }
}

export async function signOut() {
  try {
    await api.del("/api/session", { quiet401: true });
  } finally {
    location.assign("/");
  }
}

/** Builds the header and <main>; the page's existing <main> (if any) is reused. */
export function mountShell({ active = "", title = "" } = {}) {
  if (title) document.title = `${title} · drivelab`;
  const live = el("span", { class: "live-dot off", title: "live updates: off", role: "status", "aria-label": "live updates off" });
  const synthetic = el("span", { class: "pill synthetic", hidden: true, title: "this page shows data made by synthetic drivers, not by people" }, "synthetic data");
  const nav = el("nav", { "aria-label": "pages" }, el("ul", {}, NAV.map(([key, href, label]) =>
    el("li", {}, el("a", { href, "aria-current": key === active ? "page" : null }, label)))));
  const out = el("button", { type: "button", class: "link sign-out", onclick: signOut }, "Sign out");
  const header = el("header", { class: "shell" },
    el("a", { href: "/overview", class: "brand" }, "drivelab"), nav,
    el("div", { class: "shell-right" }, synthetic, live, out));
  const notices = el("div", { class: "notices", "aria-live": "polite" });
  let main = document.querySelector("main");
  if (!main) {
    main = el("main");
    document.body.append(main);
  }
  document.body.prepend(header, notices);
  if (title && !main.querySelector("h1")) main.prepend(el("h1", {}, title));

  return {
    header, main,
    setSynthetic(on) {
      synthetic.hidden = !on;
    },
    setLive(state) {
      live.className = `live-dot ${state}`;
      live.title = `live updates: ${state}`;
      live.setAttribute("aria-label", `live updates ${state}`);
    },
    /** The page has drawn what it loads first (tests and benchmarks wait for this). */
    ready() {
      document.body.dataset.ready = "1";
    },
    notice(message, kind = "info", ms = 6000) {
      const n = el("div", { class: `notice ${kind}` }, message,
        el("button", { type: "button", class: "link", "aria-label": "dismiss", onclick: () => n.remove() }, "×"));
      notices.append(n);
      if (ms) setTimeout(() => n.remove(), ms);
      return n;
    },
  };
}
