"""The leaderboard's page: one self-contained ``index.html`` (inline CSS and JavaScript from ``site/``, the data
embedded, nothing fetched) and ``leaderboard.json``.
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path
from typing import Any

from ...errors import OutputError
from ...io import atomic_write_json, atomic_write_text, ensure_dir, refuse_protected_output
from ...submission import DEFAULT_CONDITION
from ...wording import fmt_cell
from .build import Leaderboard


def _asset(name: str) -> str:
    from importlib import resources

    return resources.files("spvtp_bench").joinpath("reporting", "leaderboard", "site", name).read_text(encoding="utf-8")


def embed_json(obj: Any) -> str:
    """JSON that is safe inside a ``<script>`` element: ``<``, ``>`` and ``&`` written as ``\\u`` escapes."""
    text = json.dumps(obj, sort_keys=True, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    return (text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
            .replace("\u2028", "\\u2028").replace("\u2029", "\\u2029"))


def _e(x: Any) -> str:
    return html.escape("" if x is None else str(x), quote=True)


def _params(n: Any) -> str:
    """A card's parameter count as shown; the schema bounds it (at most 10^15), this never converts a bigger one."""
    if not isinstance(n, int) or isinstance(n, bool) or not 0 <= n <= 10**15:
        return "not stated"
    for div, unit in ((1e9, "B"), (1e6, "M"), (1e3, "k")):
        if n >= div:
            return f"{n / div:.1f}{unit} ({n:,})"
    return str(n)


def _files_text(e: dict[str, Any]) -> str:
    text = ", ".join(e["files"])
    dup = e.get("duplicates") or {}
    if dup:
        text += "; counted once: " + ", ".join(f"{f} (the rows of {k})" for f, k in dup.items())
    return text


def _detail(e: dict[str, Any], data: dict[str, Any]) -> str:
    card = e["card"]
    link = card.get("link")
    rows = [("Authors / lab", _e(card.get("authors"))),
            ("Inputs", _e(", ".join(card.get("inputs") or [])) or "none stated"),
            ("Parameters", _e(_params(card.get("parameters")))),
            ("Training seeds", _e(", ".join(str(s) for s in card.get("training_seeds") or []) or "not stated")),
            ("Prompt variant", _e(e["variant"] or "(not recorded)")),
            ("Model name in the files", _e(e["files_model"])),
            ("Link", f'<a href="{_e(link)}" rel="noopener noreferrer nofollow">{_e(link)}</a>' if link else "none"),
            ("Files", _e(_files_text(e)))]
    parts = [f'<section class="detail" id="{_e(e["id"])}">', f"<h3>{_e(e['model'])}</h3>",
             '<table class="card">' + "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows) + "</table>"]
    if card.get("notes"):
        parts.append(f'<p class="notes">{_e(card["notes"])}</p>')
    keys = [(m["key"], m["label"], m["decimals"]) for m in data["metrics"]]
    view = e["views"].get(f"all|{DEFAULT_CONDITION}")
    if view is not None:
        head = "".join(f"<th>{_e(label)}</th>" for _, label, _ in keys)
        body = ""
        for ps in view["per_seed"]:
            seed = "none" if ps["seed"] is None else ps["seed"]
            body += f"<tr><td>{_e(seed)}</td>" + "".join(f"<td>{fmt_cell(ps['metrics'][k], d)}</td>" for k, _, d in keys) + "</tr>"
        parts.append(f"<h4>Per seed (all scenes, correct prompt)</h4><div class=\"scroll\"><table class=\"seeds\">"
                     f"<tr><th>seed</th>{head}</tr>{body}</table></div>")
    if e["effects"]:
        body = ""
        for c, r in e["effects"].items():
            mark = " excl" if r["excludes_zero"] else ""
            pct = "–" if r["delta_pct"] is None else f"{r['delta_pct']:+.1f}%"
            body += (f"<tr><td>{_e(c)}</td><td>{r['value']:.2f}</td><td class=\"delta{mark}\">{r['delta']:+.2f}</td>"
                     f"<td>[{r['ci_low']:+.2f}, {r['ci_high']:+.2f}]</td><td>{pct}</td></tr>")
        parts.append("<h4>Prompt conditions (FDE cm, change against the correct prompt, 95% paired bootstrap)</h4>"
                     "<table class=\"effects\"><tr><th>condition</th><th>FDE</th><th>ΔFDE</th><th>95% CI</th>"
                     f"<th>Δ%</th></tr>{body}</table>")
    for v, per in e["other_variants"].items():
        main = per.get(DEFAULT_CONDITION) or next(iter(per.values()))
        if main is None:
            continue
        cells = "".join(f"<td>{fmt_cell(main['metrics'][k], d)}</td>" for k, _, d in keys)
        parts.append(f"<h4>Other variant: {_e(v)} (not ranked)</h4><div class=\"scroll\"><table class=\"seeds\">"
                     f"<tr>{''.join(f'<th>{_e(label)}</th>' for _, label, _ in keys)}</tr><tr>{cells}</tr></table></div>")
    figs = e.get("figures") or {}
    if figs:
        parts.append('<div class="figures">' + "".join(
            f'<figure><img alt="{_e(name)} figure of {_e(e["model"])}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{_e(name)}</figcaption></figure>" for name, b64 in figs.items()) + "</div>")
    else:
        parts.append('<p class="muted">Figures not available (build with matplotlib, the [plots] extra).</p>')
    parts.append('<p><a href="#top">back to the table</a></p></section>')
    return "\n".join(parts)


def _invalid(data: dict[str, Any]) -> str:
    if not data["invalid"]:
        return ""
    items = []
    for s in data["invalid"]:
        lis = "".join(f"<li><code>[{_e(i['code'])}]</code> {_e(i['file'])}: {_e(i['message'])} "
                      f"<span class=\"fix\">(fix: {_e(i['fix'])})</span></li>" for i in s["issues"])
        items.append(f'<li class="invalid-sub" id="{_e(s["id"])}"><strong>{_e(s["model"])}</strong> '
                     f"(folder {_e(s['folder'])})<ul>{lis}</ul></li>")
    return (f"<section id=\"invalid\"><h2>Not ranked ({len(data['invalid'])})</h2>"
            "<p>These submissions were refused; each line is what <code>spvtp-bench submit-check</code> prints.</p>"
            f"<ul>{''.join(items)}</ul></section>")


def public_data(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` as ``leaderboard.json`` and the page embed it: each entry's figures by name only (the PNGs are
    in the page's detail sections)."""
    return {**data, "entries": [{**e, "figures": sorted(e.get("figures") or {})} for e in data["entries"]]}


#: the template's slots: ``/*CSS*/``, ``/*JS*/`` and ``@@NAME@@``
_SLOT = re.compile(r"/\*(CSS|JS)\*/|@@([A-Z]+)@@")


def fill_template(template: str, slots: dict[str, str]) -> str:
    """Every slot of ``template`` replaced in one pass over the template only: text put into a slot (a model
    name ``@@DETAILS@@``, CSS or JavaScript holding a slot's spelling) is never searched again.

    Raises:
        KeyError: the template names a slot ``slots`` lacks.
    """
    return _SLOT.sub(lambda m: slots[m.group(1) or m.group(2)], template)


def render_page(data: dict[str, Any]) -> str:
    """The self-contained HTML page: inline CSS and JavaScript, the data embedded, nothing fetched."""
    built = f" · built {_e(data['built_at'])}" if data.get("built_at") else ""
    main = data["rankings"].get(f"all|{DEFAULT_CONDITION}", {}).get("order", [])
    ranked = sorted(data["entries"], key=lambda e: (main.index(e["id"]) if e["id"] in main else len(main), e["id"]))
    details = "\n".join(_detail(e, data) for e in ranked)
    return fill_template(_asset("leaderboard.html"), {
        "CSS": _asset("leaderboard.css"), "JS": _asset("leaderboard.js"),
        "DATA": embed_json(public_data(data)), "RULE": _e(data["ranking_rule"]), "DETAILS": details,
        "INVALID": _invalid(data),
        "FOOTER": f"protocol {_e(data['protocol_id'])} · spvtp-bench {_e(data['tool_version'])}{built}",
        "SUMMARY": _e(f"{len(data['entries'])} ranked, {len(data['invalid'])} not ranked; "
                      f"{data['protocol']['n_samples']} validation samples in {data['protocol']['n_episodes']} episodes"),
    })


def check_site_out(out: str | Path, submissions_dir: str | Path | None = None) -> None:
    """Refuse a site folder inside a ground-truth bundle or a data root, or that is the submissions folder or lies
    inside it (``index.html`` written into a submission folder would become part of that submission).

    Raises:
        OutputError: ``out`` is one of these places.
    """
    refuse_protected_output(out, "leaderboard")
    if submissions_dir is None:
        return
    o, subs = Path(out).expanduser().resolve(), Path(submissions_dir).expanduser().resolve()
    if o == subs or subs in o.parents:
        raise OutputError("refusing to write the leaderboard into the submissions folder"
                          + ("" if o == subs else f" ({subs})"), where=str(Path(out).expanduser()),
                          fix="choose an --out folder outside the submissions folder")


def write_site(board: Leaderboard, out: str | Path) -> tuple[Path, Path]:
    """Write ``OUT/index.html`` and ``OUT/leaderboard.json`` atomically; returns both paths.

    Raises:
        OutputError: ``out`` lies in a bundle, a data root or the submissions folder (``check_site_out``).
    """
    check_site_out(out, board.submissions_dir)
    d = ensure_dir(out)
    page, js = d / "index.html", d / "leaderboard.json"
    atomic_write_json(js, public_data(board.data))
    atomic_write_text(page, render_page(board.data))
    return page, js
