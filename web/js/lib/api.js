// The API client of every page: JSON in and out, the CSRF header on mutating calls, and one
// error type. Pages never see the admin token: the browser sends the HttpOnly session cookie.
//
//   import { api, ApiError } from "/js/lib/api.js";
//   const runs = await api.get("/api/runs", { limit: 50, sort: "-created_at" });
//   try { await api.post("/api/experiments", { name }); }
//   catch (e) { if (e instanceof ApiError) showFieldErrors(form, e.fieldErrors); }

const MUTATING = new Set(["POST", "PUT", "PATCH", "DELETE"]);
const CSRF_COOKIE = "drivelab_csrf";

/** An error answer: `status`, the API's `detail` list, and `fieldErrors` {field: message}. */
export class ApiError extends Error {
  constructor(status, detail) {
    const list = normalizeDetail(detail);
    super(list.map((d) => d.msg).join("; ") || `HTTP ${status}`);
    this.name = "ApiError";
    this.status = status;
    this.detail = list;
    this.fieldErrors = {};
    for (const d of list) {
      // The field is the last string element of `loc` (["body", "config", "total_steps"]).
      const field = [...(d.loc || [])].reverse().find((p) => typeof p === "string");
      const key = field && !["body", "query", "path", "header", "cookie"].includes(field) ? field : "";
      this.fieldErrors[key] = this.fieldErrors[key] ? `${this.fieldErrors[key]}; ${d.msg}` : d.msg;
    }
  }
}

function normalizeDetail(detail) {
  if (Array.isArray(detail)) return detail.map((d) => ({ loc: d.loc || [], msg: String(d.msg ?? d), type: d.type }));
  if (detail == null) return [];
  return [{ loc: [], msg: typeof detail === "string" ? detail : JSON.stringify(detail) }];
}

export function csrfToken() {
  const hit = document.cookie.split("; ").find((c) => c.startsWith(CSRF_COOKIE + "="));
  return hit ? decodeURIComponent(hit.slice(CSRF_COOKIE.length + 1)) : "";
}

/** `path` with `query` ({k: v}; null/undefined/"" left out, arrays repeated). */
export function url(path, query) {
  const params = new URLSearchParams();
  for (const [k, v] of Object.entries(query || {})) {
    if (v === undefined || v === null || v === "") continue;
    for (const item of Array.isArray(v) ? v : [v]) params.append(k, String(item));
  }
  const qs = params.toString();
  return qs ? `${path}${path.includes("?") ? "&" : "?"}${qs}` : path;
}

let onUnauthorized = () => {
  const here = location.pathname + location.search;
  if (location.pathname !== "/") location.assign(`/?next=${encodeURIComponent(here)}`);
};

/** What a 401 does (default: go to the sign-in page, coming back here afterwards). */
export function setUnauthorizedHandler(fn) {
  onUnauthorized = fn;
}

/**
 * request(method, path, {query, json, body, contentType, headers, signal, raw, quiet401})
 * JSON answers are parsed; `raw: true` gives the Response. Errors throw ApiError.
 */
export async function request(method, path, opts = {}) {
  const headers = new Headers(opts.headers || {});
  let body = opts.body;
  if (opts.json !== undefined) {
    body = JSON.stringify(opts.json);
    headers.set("Content-Type", "application/json");
  } else if (opts.contentType) {
    headers.set("Content-Type", opts.contentType);
  }
  if (MUTATING.has(method)) headers.set("X-CSRF-Token", csrfToken());
  let res;
  try {
    res = await fetch(url(path, opts.query), {
      method, headers, body, signal: opts.signal, credentials: "same-origin",
    });
  } catch (e) {
    if (e.name === "AbortError") throw e;
    throw new ApiError(0, "the server cannot be reached: is `drivelab serve` running?");
  }
  if (!res.ok && res.status !== 304) {
    let detail = res.statusText;
    try {
      detail = (await res.json()).detail;
    } catch { /* not JSON: keep the status text */ }
    const err = new ApiError(res.status, detail);
    if (res.status === 401 && !opts.quiet401) onUnauthorized(err);
    throw err;
  }
  if (opts.raw) return res;
  if (res.status === 204 || res.status === 304) return null;
  const type = res.headers.get("content-type") || "";
  return type.includes("json") ? res.json() : res.text();
}

export const api = {
  get: (path, query, opts = {}) => request("GET", path, { ...opts, query }),
  post: (path, json, opts = {}) => request("POST", path, { ...opts, json }),
  put: (path, json, opts = {}) => request("PUT", path, { ...opts, json }),
  patch: (path, json, opts = {}) => request("PATCH", path, { ...opts, json }),
  del: (path, opts = {}) => request("DELETE", path, opts),
  request,
};

/** Every item of a paginated list (`{items, total, limit, offset}`), page by page. */
export async function getAll(path, query = {}, pageSize = 500) {
  const items = [];
  for (let offset = 0; ; offset += pageSize) {
    const page = await api.get(path, { ...query, limit: pageSize, offset });
    items.push(...page.items);
    if (items.length >= page.total || page.items.length === 0) return items;
  }
}
