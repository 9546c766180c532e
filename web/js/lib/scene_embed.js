// The viser 3D view inside a dashboard page, and "show this in the view".
//
//   import { embedScene, showInScene } from "/js/lib/scene_embed.js";
//   const scene = await embedScene(document.getElementById("scene-view"));  // an <iframe>
//   await showInScene("run", 3);      // or "evaluation", "drive", "gp_fit"
//
// The view is its own server (`drivelab serve --scene-port`, default the API port + 1) on the
// same host; a choice goes through the API (`POST /api/scene/selection`), and the scene
// server loads it in the background, so every open view follows it.

import { api } from "/js/lib/api.js";
import { el } from "/js/lib/format.js";

let info = null;

async function sceneInfo() {
  if (!info) info = await api.get("/api/scene");
  return info;
}

/** Puts the 3D view into `container`; resolves to {iframe, port} or null without a view. */
export async function embedScene(container, { height = "520px" } = {}) {
  const { port } = await sceneInfo();
  if (!port) {
    container.replaceChildren(el("p", { class: "muted" }, "The 3D view is off (drivelab serve --scene-port 0)."));
    return null;
  }
  const src = `${location.protocol}//${location.hostname}:${port}/`;
  const iframe = el("iframe", {
    src,
    title: "3D view of the road, the drives and the human band",
    loading: "lazy",
    style: { width: "100%", height, border: "1px solid var(--line)", borderRadius: "var(--radius)" },
  });
  const open = el("a", { href: src, target: "_blank", rel: "noopener" }, "open the 3D view on its own");
  container.replaceChildren(iframe, el("p", { class: "muted" }, open));
  return { iframe, port };
}

/** Shows a run (its newest evaluation), an evaluation, a drive or a GP fit in the view. */
export async function showInScene(kind, id) {
  return api.post("/api/scene/selection", { kind, id: Number(id) });
}
