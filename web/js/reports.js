// Reports: the study reports that `drivelab reproduce` published (GET /api/reports), newest
// first, each linked to its self-contained page.
import { api } from "/js/lib/api.js";
import { el, fmtDate, fmtDuration, syntheticLabel } from "/js/lib/format.js";
import { mountShell, requireSession } from "/js/lib/shell.js";
import { renderTable } from "/js/lib/table.js";

await requireSession();
const shell = mountShell({ active: "reports", title: "Reports" });
const { items } = await api.get("/api/reports");
shell.setSynthetic(items.some((r) => r.synthetic));
renderTable(document.getElementById("reports"), {
  columns: [
    { key: "title", label: "Report", render: (r) => el("a", { href: r.url }, r.title) },
    { key: "name", label: "Folder" },
    { key: "profile", label: "Profile" },
    { key: "made_at", label: "Made", render: (r) => fmtDate(r.made_at) },
    { key: "total_seconds", label: "Took", num: true,
      render: (r) => (r.total_seconds == null ? "–" : fmtDuration(r.total_seconds)) },
    { key: "claims", label: "Claims measured", num: true,
      render: (r) => `${r.claims_measured} of ${r.claims_total}` },
    { key: "synthetic", label: "Data", render: (r) => (r.synthetic ? syntheticLabel() : "people") },
  ],
  rows: items,
  rowKey: "name",
  caption: "Study reports, newest first",
  empty: el("span", {}, "No report yet: run ", el("code", {}, "drivelab reproduce --profile quick"), "."),
});
shell.ready();
