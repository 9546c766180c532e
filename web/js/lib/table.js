// HTML tables (screen readers and tests read them), with sortable headers and a pager.
//
//   import { renderTable, pager } from "/js/lib/table.js";
//   renderTable(box, {
//     columns: [{ key: "name", label: "Run", sort: "name", render: (r) => el("a", {href: ...}, r.name) },
//               { key: "last_step", label: "Steps", num: true }],
//     rows, sort: "-created_at", onSort: (s) => reload(s),
//     empty: "No runs yet: create one on the New run page.", caption: "Runs",
//   });
//   pager(box2, { total, limit, offset, onPage: (offset) => reload(offset) });

import { el, fmtNum } from "/js/lib/format.js";

export function renderTable(container, { columns, rows, sort = null, onSort = null, empty = "Nothing here yet.", caption = null, rowKey = null, rowClass = null, stack = true, compact = false }) {
  container.replaceChildren();
  if (!rows || rows.length === 0) {
    container.append(el("p", { class: "empty" }, empty));
    return null;
  }
  const key = sort ? sort.replace(/^-/, "") : null;
  const desc = sort ? sort.startsWith("-") : false;
  const head = el("tr", {}, columns.map((c) => {
    const th = el("th", { scope: "col", class: c.num ? "num" : null });
    if (c.sort && onSort) {
      const active = key === c.sort;
      th.setAttribute("aria-sort", active ? (desc ? "descending" : "ascending") : "none");
      th.append(el("button", {
        type: "button", class: "sort",
        onclick: () => onSort(active && !desc ? `-${c.sort}` : c.sort),
      }, c.label, active ? (desc ? " ▼" : " ▲") : ""));
    } else {
      th.append(c.label);
    }
    return th;
  }));
  const body = el("tbody", {}, rows.map((r) => {
    const tr = el("tr", {
      dataset: rowKey ? { key: String(r[rowKey]) } : {},
      class: rowClass ? rowClass(r) : null,
    });
    for (const c of columns) {
      const v = c.render ? c.render(r) : r[c.key];
      const td = el("td", { class: c.num ? "num" : null, "data-label": c.label });
      td.append(v instanceof Node ? v : c.num && typeof v === "number" ? fmtNum(v) : String(v ?? "–"));
      tr.append(td);
    }
    return tr;
  }));
  const table = el("table", { class: ["data", stack && "stack", compact && "compact"].filter(Boolean).join(" ") }, caption ? el("caption", {}, caption) : null, el("thead", {}, head), body);
  container.append(el("div", { class: "table-scroll" }, table));
  return table;
}

export function pager(container, { total, limit, offset, onPage }) {
  container.replaceChildren();
  if (total <= limit) {
    container.append(el("span", { class: "muted" }, total === 1 ? "1 row" : `${total} rows`));
    return;
  }
  const last = Math.max(0, Math.floor((total - 1) / limit) * limit);
  container.append(
    el("button", { type: "button", disabled: offset <= 0, onclick: () => onPage(Math.max(0, offset - limit)) }, "‹ Previous"),
    el("span", { class: "muted" }, ` ${offset + 1}–${Math.min(total, offset + limit)} of ${total} `),
    el("button", { type: "button", disabled: offset >= last, onclick: () => onPage(offset + limit) }, "Next ›"),
  );
}
