// rulelang monitor: draws the state the server reports onto the server-rendered diagrams.
// Plain JavaScript, no build step. Playback keeps its position here and asks the server for
// the state of a step; live mode polls the current state.
(function () {
  "use strict";
  const mode = document.body.dataset.mode;
  const labels = JSON.parse(document.getElementById("labels").textContent);
  const $ = (id) => document.getElementById(id);
  let step = 0, steps = 0, times = [], playing = false, timer = null, pinned = null;
  let current = null;

  function fmt(t) { return (typeof t === "number" ? t : 0).toFixed(3); }
  function brief(data) {
    const text = JSON.stringify(data);
    return text && text.length > 90 ? text.slice(0, 87) + "…" : (text || "");
  }
  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }

  async function fetchState(query) {
    const r = await fetch("/api/state" + query, { cache: "no-store" });
    if (!r.ok) throw new Error("the monitor server answered " + r.status);
    return r.json();
  }

  function running(s) {
    const byNet = new Map();
    for (const inst of s.instances) {
      if (!byNet.has(inst.net)) byNet.set(inst.net, []);
      byNet.get(inst.net).push(inst);
    }
    return byNet;
  }

  function drawPanel(panel, insts) {
    const net = panel.dataset.net;
    const marked = new Set(), enabled = new Set();
    for (const i of insts) { i.marked.forEach((m) => marked.add(m)); i.enabled.forEach((t) => enabled.add(t)); }
    panel.querySelectorAll("g.place").forEach((g) => g.classList.toggle("marked", marked.has(g.id)));
    panel.querySelectorAll("g.transition").forEach((g) => g.classList.toggle("enabled", enabled.has(g.id)));
    const info = panel.querySelector(".instance-info");
    info.textContent = insts.map((i) => `instance ${i.instance ?? "?"}` +
      (i.owner ? ` of ${i.owner}` : "") + `, marked: ${i.marking.join(", ")} since ${fmt(i.since)} s`).join("; ");
    const list = panel.querySelector(".enabled-list");
    list.replaceChildren();
    for (const t of enabled) {
      const li = el("li", "mono", (labels[net] && labels[net][t]) || t);
      li.dataset.transition = t;
      list.appendChild(li);
    }
    if (!enabled.size) list.appendChild(el("li", "muted", "none"));
  }

  function drawTabs(byNet, s) {
    const tabs = $("tabs");
    tabs.replaceChildren();
    const names = [...byNet.keys()];
    if (pinned && !byNet.has(pinned)) pinned = null;
    const auto = s.change && byNet.has(s.change.net) ? s.change.net : names[0];
    const chosen = pinned || auto;
    for (const name of names) {
      const b = el("button", "tab" + (name === chosen ? " active" : ""), name);
      b.setAttribute("role", "tab");
      b.id = "tab-" + name;
      b.onclick = () => { pinned = name; render(current); };
      tabs.appendChild(b);
    }
    document.querySelectorAll(".net-panel").forEach((p) => { p.hidden = p.dataset.net !== chosen; });
    $("none-running").hidden = names.length > 0;
    if (chosen) keepInView(document.getElementById("panel-" + chosen));
  }

  // Scroll the shown diagram (not the page) so that its first marked place is visible.
  function keepInView(panel) {
    const box = panel && panel.querySelector(".diagram");
    const g = panel && panel.querySelector("g.place.marked");
    if (!box || !g) return;
    const r = g.getBoundingClientRect(), b = box.getBoundingClientRect();
    if (r.top < b.top || r.bottom > b.bottom) box.scrollTop += (r.top - b.top) - box.clientHeight / 2;
    if (r.left < b.left || r.right > b.right) box.scrollLeft += (r.left - b.left) - box.clientWidth / 2;
  }

  function drawItems(s) {
    const items = $("items");
    items.replaceChildren();
    for (const it of s.items) {
      const what = it.kind === "message"
        ? `${it.events.length ? it.events.join(" / ") : "(no event)"} on ${it.topic}`
        : `${it.command || "command"} → ${it.topic}${it.net ? " by " + it.net : ""}`;
      const li = el("li", `${it.kind}${it.new ? " new" : ""}`);
      li.append(el("span", "t", fmt(it.t)), el("span", "kind", it.kind === "message" ? "⇢" : "⇠"),
        el("span", "what", what), el("span", "data mono", brief(it.data)));
      items.appendChild(li);
    }
    if (!s.items.length) items.appendChild(el("li", "muted", "nothing yet"));
    const hist = $("history");
    hist.replaceChildren();
    for (const h of s.history) {
      const li = el("li", "status-" + h.status);
      li.append(el("span", "t", fmt(h.t)), el("span", "what", `${h.net} ${h.status}`),
        el("span", "data", h.detail || h.marking.join(", ")));
      hist.appendChild(li);
    }
    if (!s.history.length) hist.appendChild(el("li", "muted", "nothing yet"));
  }

  function describe(c) {
    if (!c) return "—";
    const how = c.transition ? ` by ${c.transition}` + (c.cause ? ` (${c.cause})` : "") : "";
    return `${fmt(c.t)} s: ${c.net}${c.instance != null ? "#" + c.instance : ""} ${c.status}${how}` +
      (c.marking.length ? ` → ${c.marking.join(", ")}` : "") + (c.detail ? ` — ${c.detail}` : "");
  }

  function render(s) {
    if (!s) return;
    current = s;
    $("time").textContent = fmt(s.t);
    $("change").textContent = describe(s.change);
    const byNet = running(s);
    document.querySelectorAll(".net-panel").forEach((p) => drawPanel(p, byNet.get(p.dataset.net) || []));
    drawTabs(byNet, s);
    drawItems(s);
    if (mode === "playback") {
      step = s.step; steps = s.steps;
      $("stepinfo").textContent = `step ${step} / ${steps}` + (s.truncated ? " (log cut)" : "");
      $("slider").max = String(steps);
      $("slider").value = String(step);
      $("back").disabled = step <= 0;
      $("forward").disabled = step >= steps;
    } else {
      $("live-status").textContent = s.error ? s.error : (s.connected ? "live" : "waiting for the dispatcher…");
    }
    document.body.dataset.step = String(s.step);
  }

  // After the whole state is drawn, body[data-shown] names the query it answers: a reader
  // (a test, a screenshot script) waits for it instead of for one label that changes first.
  async function go(query) {
    try { render(await fetchState(query)); document.body.dataset.shown = query; }
    catch (e) { $("change").textContent = String(e); stop(); }
  }

  function stop() {
    playing = false;
    if (timer) clearTimeout(timer);
    timer = null;
    if (mode === "playback") $("play").textContent = "▶ play";
  }

  function scheduleNext() {
    if (!playing) return;
    if (step >= steps) { stop(); return; }
    const speed = Number($("speed").value) || 1;
    const gap = step > 0 ? times[step] - times[step - 1] : times[0];
    timer = setTimeout(async () => { await go(`?step=${step + 1}`); scheduleNext(); },
      Math.max(0, (gap || 0) * 1000 / speed));
  }

  async function setupPlayback() {
    times = await (await fetch("/api/times", { cache: "no-store" })).json();
    $("forward").onclick = () => { stop(); go(`?step=${step + 1}`); };
    $("back").onclick = () => { stop(); go(`?step=${Math.max(0, step - 1)}`); };
    $("play").onclick = () => {
      if (playing) { stop(); return; }
      playing = true; $("play").textContent = "⏸ pause"; scheduleNext();
    };
    $("slider").oninput = () => { stop(); go(`?step=${$("slider").value}`); };
    $("jump").onsubmit = (e) => { e.preventDefault(); stop(); go(`?t=${encodeURIComponent($("jumpt").value || "0")}`); };
    document.addEventListener("keydown", (e) => {
      if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
      if (e.key === "ArrowRight") { e.preventDefault(); $("forward").click(); }
      if (e.key === "ArrowLeft") { e.preventDefault(); $("back").click(); }
      if (e.key === " ") { e.preventDefault(); $("play").click(); }
    });
    await go("?step=0");
  }

  function setupLive() {
    const poll = async () => { await go(""); setTimeout(poll, 500); };
    poll();
  }

  if (mode === "playback") setupPlayback(); else setupLive();
})();
