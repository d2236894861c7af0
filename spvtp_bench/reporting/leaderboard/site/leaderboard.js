// The leaderboard table: rendered from the embedded data, every user-supplied string set as text, never as HTML.
(function () {
  "use strict";
  var data = JSON.parse(document.getElementById("lb-data").textContent);
  var state = { scope: "all", condition: data.conditions.indexOf("correct") >= 0 ? "correct" : data.conditions[0],
                phase: "", sortKey: "rank", sortDir: 1 };
  var byId = {};
  data.entries.forEach(function (e) { byId[e.id] = e; });

  function el(tag, text, cls) {
    var n = document.createElement(tag);
    if (text !== undefined && text !== null) { n.textContent = String(text); }
    if (cls) { n.className = cls; }
    return n;
  }

  function fill(select, values, labels) {
    values.forEach(function (v, i) {
      var o = el("option", labels ? labels[i] : v);
      o.value = v;
      select.appendChild(o);
    });
  }

  function columns() {
    var cols = [{ key: "rank", label: "Rank", kind: "rank" }, { key: "model", label: "Model", kind: "text" },
                { key: "seeds", label: "Seeds", kind: "num" }];
    function metric(m) { cols.push({ key: m.key, label: m.label + (m.unit ? " " + m.unit : ""), kind: "metric", metric: m }); }
    data.metrics.filter(function (m) { return m.main; }).forEach(metric);
    if (state.condition === "correct" && !state.phase) {
      data.reliance_conditions.forEach(function (c) {
        cols.push({ key: "rel:" + c, label: "\u0394FDE " + c, kind: "reliance", condition: c });
      });
    }
    data.metrics.filter(function (m) { return !m.main; }).forEach(metric);
    cols.push({ key: "authors", label: "Authors", kind: "text" }, { key: "variant", label: "Variant", kind: "text" });
    return cols;
  }

  function viewOf(e) {
    if (state.phase) {
      var p = e.phases && e.phases[state.phase];
      return p ? (p[state.scope + "|" + state.condition] || null) : null;
    }
    return e.views[state.scope + "|" + state.condition] || null;
  }

  function ranking() {
    return state.phase ? null : (data.rankings[state.scope + "|" + state.condition] || null);
  }

  function value(e, col, view, rk) {
    if (col.kind === "rank") { return rk ? rk.rank[e.id] : null; }
    if (col.key === "model") { return e.model; }
    if (col.key === "authors") { return e.card.authors || ""; }
    if (col.key === "variant") { return e.variant || ""; }
    if (col.key === "seeds") { return viewSeeds(e, view); }
    if (col.kind === "metric") { return view && view.metrics ? view.metrics[col.key] : null; }
    if (col.kind === "reliance") { var r = reliance(e, col.condition); return r ? r.delta : null; }
    return null;
  }

  // the seeds of the view's rows (a phase view has the seeds of its scope and condition), never the entry's
  function viewSeeds(e, view) {
    var v = view && view.seeds ? view : e.views[state.scope + "|" + state.condition];
    return v && v.seeds ? v.seeds.length : null;
  }

  // the prompt-reliance result of the view's scope: a scene's columns come from that scene's samples
  function reliance(e, condition) {
    var per = e.reliance && e.reliance[state.scope];
    return per ? (per[condition] || null) : null;
  }

  function fmt(v, d) { return v === null || v === undefined ? "\u2013" : Number(v).toFixed(d); }

  function rows() {
    var rk = ranking();
    var cols = columns();
    var col = cols.filter(function (c) { return c.key === state.sortKey; })[0] || cols[0];
    var list = data.entries.filter(function (e) { return viewOf(e) !== null; });
    var order = rk ? rk.order : [];
    function base(a, b) {
      var ia = order.indexOf(a.id), ib = order.indexOf(b.id);
      if (ia !== ib) { return ia - ib; }
      // no ranking (a phase view): by the primary metric in its direction, missing values last, then by id
      var pa = data.primary_metric, va = viewOf(a).metrics[pa], vb = viewOf(b).metrics[pa];
      var na = va === null || va === undefined, nb = vb === null || vb === undefined;
      if (na !== nb) { return na ? 1 : -1; }
      if (!na && va !== vb) { return (data.higher_is_better ? -1 : 1) * (va - vb); }
      return a.id < b.id ? -1 : 1;
    }
    list.sort(function (a, b) {
      if (col.key === "rank") { return state.sortDir * base(a, b); }
      var va = value(a, col, viewOf(a), rk), vb = value(b, col, viewOf(b), rk);
      var na = va === null || va === undefined, nb = vb === null || vb === undefined;
      if (na || nb) { return na === nb ? base(a, b) : (na ? 1 : -1); }
      if (va < vb) { return -state.sortDir; }
      if (va > vb) { return state.sortDir; }
      return base(a, b);
    });
    return { list: list, cols: cols, rk: rk };
  }

  function render() {
    var r = rows();
    var head = document.getElementById("head");
    head.textContent = "";
    r.cols.forEach(function (c) {
      var th = el("th", c.label);
      if (c.kind === "reliance") {
        th.textContent = "\u0394FDE";
        th.appendChild(el("span", c.condition, "sub"));
        th.title = "FDE change (cm) under " + c.condition + " against the correct prompt, 95% paired bootstrap interval";
      }
      th.setAttribute("data-key", c.key);
      if (c.metric) { th.title = (c.metric.higher_is_better ? "higher" : "lower") + " is better"; }
      if (c.key === data.primary_metric) { th.className = "primary"; }
      if (c.kind === "text") { th.className = "text"; }
      if (c.key === state.sortKey) { th.className += " sorted" + (state.sortDir > 0 ? "" : " asc"); }
      th.addEventListener("click", function () { sortBy(c); });
      head.appendChild(th);
    });
    var body = document.getElementById("rows");
    body.textContent = "";
    var shared = {};
    if (r.rk) {
      Object.keys(r.rk.rank).forEach(function (id) { var k = r.rk.rank[id]; shared[k] = (shared[k] || 0) + 1; });
    }
    r.list.forEach(function (e) {
      var view = viewOf(e);
      var tr = el("tr");
      tr.setAttribute("data-id", e.id);
      r.cols.forEach(function (c) {
        var td;
        var v = value(e, c, view, r.rk);
        if (c.kind === "rank") {
          td = el("td", v === null ? "\u2013" : v, "rank" + (v !== null && shared[v] > 1 ? " tie" : ""));
          if (v !== null && shared[v] > 1) { td.title = "tied: the paired bootstrap cannot tell these apart"; }
        } else if (c.key === "model") {
          td = el("td", null, "model");
          var a = el("a", e.model);
          a.href = "#" + e.id;
          td.appendChild(a);
        } else if (c.kind === "metric") {
          var d = c.metric.decimals, sd = view.std ? view.std[c.key] : null;
          td = el("td", fmt(v, d) + (sd !== null && sd !== undefined ? " \u00b1 " + fmt(sd, d) : ""));
          if (c.key === data.primary_metric) { td.className = "primary"; }
        } else if (c.kind === "reliance") {
          var rel = reliance(e, c.condition);
          td = el("td", rel ? (rel.delta >= 0 ? "+" : "") + fmt(rel.delta, 2) : "\u2013");
          if (rel) {
            td.appendChild(el("span", " [" + fmt(rel.ci_low, 2) + ", " + fmt(rel.ci_high, 2) + "]", "ci"));
            if (rel.excludes_zero) { td.className = "excl"; }
          }
        } else {
          td = el("td", v, c.kind === "text" ? "text" : "");
        }
        td.setAttribute("data-key", c.key);
        tr.appendChild(td);
      });
      body.appendChild(tr);
    });
    var note = [];
    var missing = data.entries.length - r.list.length;
    if (missing > 0) { note.push(missing + " submission(s) have no results in this view"); }
    if (state.phase) { note.push("phase views are ordered by value only (no significance tiers)"); }
    if (r.rk && r.rk.few_episodes) {
      note.push("tiers rest on " + r.rk.n_episodes + " validation episodes, too few for a trustworthy interval");
    }
    document.getElementById("view-note").textContent = note.join("; ");
  }

  function sortBy(c) {
    if (state.sortKey === c.key) {
      state.sortDir = -state.sortDir;
    } else {
      state.sortKey = c.key;
      state.sortDir = c.metric && c.metric.higher_is_better ? -1 : 1;
    }
    render();
  }

  var scope = document.getElementById("scope"), cond = document.getElementById("condition");
  var phase = document.getElementById("phase");
  fill(scope, data.scopes, data.scopes.map(function (s) { return s === "all" ? "all scenes" : s; }));
  fill(cond, data.conditions);
  cond.value = state.condition;
  if (data.phases.length) {
    fill(phase, [""].concat(data.phases.map(function (p) { return p.key; })),
         ["whole chunk"].concat(data.phases.map(function (p) { return p.label; })));
  } else {
    fill(phase, [""], ["not available"]);
    phase.disabled = true;
    phase.title = "per-phase and pick/place results are not available for these submissions";
  }
  scope.addEventListener("change", function () { state.scope = scope.value; render(); });
  cond.addEventListener("change", function () { state.condition = cond.value; render(); });
  phase.addEventListener("change", function () { state.phase = phase.value; render(); });
  render();
  window.spvtpLeaderboard = { data: data, state: state, render: render, byId: byId };
})();
