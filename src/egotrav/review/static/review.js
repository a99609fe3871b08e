"use strict";
// The review page: the listing comes once from api/dataset; each decision is one POST, sent in order.

const $ = (id) => document.getElementById(id);
const SVG = "http://www.w3.org/2000/svg";
const PREFETCH = 4; // samples ahead whose images load while the current one is looked at
let data, decisions, shown = [], current = 0, saving = Promise.resolve();

const imageUrl = (folder, id) => `files/${folder}/${encodeURIComponent(id)}.png?v=${data.version}`;
const confidence = (item) => (item.confidence == null ? "–" : item.confidence.toFixed(2));

async function load() {
  const response = await fetch("api/dataset");
  data = await response.json();
  if (!response.ok) {  // review.jsonl edited by hand into something that is not decisions: the server says so
    $("status").className = "error";
    $("status").textContent = data.error;
    return;
  }
  decisions = data.decisions;
  $("dataset").textContent = data.name;
  const reasons = [...new Set(data.skipped.map((s) => s.reason))].sort();
  const options = [["samples", "samples"], ["everything", "samples and skipped frames"], ["skipped", "skipped frames"],
                   ...reasons.map((r) => [`reason:${r}`, `skipped: ${r}`])];
  $("show").replaceChildren(...options.map(([value, text]) => new Option(text, value)));
  filter();
}

function passes(item) {
  const show = $("show").value;
  const skipped = "reason" in item;
  if (show === "samples" ? skipped : show === "skipped" ? !skipped : show.startsWith("reason:") && item.reason !== show.slice(7)) {
    return false;
  }
  const low = Number($("low").value), high = Number($("high").value);
  if (item.confidence == null) return low <= 0 && high >= 1;
  return item.confidence >= low && item.confidence <= high;
}

function filter() {
  const keep = shown[current]?.id;
  shown = [...data.samples, ...data.skipped].filter(passes);
  $("list").replaceChildren(...shown.map((item, index) => {
    const row = document.createElement("li");
    row.dataset.id = item.id;
    row.innerHTML = `<span></span><span class="${"reason" in item ? "reason" : ""}"></span>`;
    row.children[0].textContent = item.id;
    row.children[1].textContent = "reason" in item ? item.reason : confidence(item);
    row.addEventListener("click", () => show(index));
    return row;
  }));
  show(Math.max(0, shown.findIndex((item) => item.id === keep)));
}

function show(index) {
  current = Math.min(Math.max(index, 0), shown.length - 1);
  const item = shown[current];
  counts();
  $("panels").hidden = $("buttons").hidden = !item || "reason" in item;
  if (!item) {
    $("title").textContent = "Nothing to show";
    $("details").textContent = "No sample or skipped frame passes the filters above.";
    return;
  }
  document.querySelectorAll("#list li").forEach((row, i) => {
    row.classList.toggle("current", i === current);
    row.dataset.decision = decisions[row.dataset.id] || "";
  });
  document.querySelector("#list li.current").scrollIntoView({ block: "nearest" });
  $("title").textContent = item.id;
  if ("reason" in item) {
    $("details").textContent = `Skipped, no sample: ${item.reason}` + (item.frame == null ? "" : ` · frame ${item.frame}`);
    return;
  }
  const signals = Object.entries(item.confidence_signals || {}).map(([name, value]) => `${name} ${Number(value).toFixed(2)}`);
  const decision = decisions[item.id];
  const mark = document.createElement("span");
  mark.className = decision ? `decision-${decision}` : "";
  mark.textContent = decision || "not reviewed";
  $("details").replaceChildren(`confidence ${confidence(item)}` + (signals.length ? ` (${signals.join(", ")})` : "")
    + (item.rule ? ` · rule ${item.rule}` : "") + (item.frame == null ? "" : ` · frame ${item.frame}`) + " · ", mark);
  $("steps").replaceChildren();
  const frame = imageUrl("images", item.id);
  document.querySelectorAll("img.frame").forEach((img) => { img.src = frame; });
  const steps = document.querySelector("img.frame");
  steps.onload = () => footsteps(item, steps);
  if (steps.complete) footsteps(item, steps);
  $("mask").style.maskImage = item.mask ? `url("${imageUrl("masks", item.id)}")` : "none";
  $("mask").hidden = !item.mask;
  $("mask-caption").textContent = item.mask ? "prompt mask" : "prompt mask (none in this dataset)";
  $("label").style.maskImage = `url("${imageUrl("labels", item.id)}")`;
  prefetch();
}

function footsteps(item, img) {
  const svg = $("steps"), size = img.naturalWidth / 80;
  svg.setAttribute("viewBox", `0 0 ${img.naturalWidth} ${img.naturalHeight}`);
  const circle = (u, v, r, kind) => {
    const c = document.createElementNS(SVG, "circle");
    // +0.5: a pixel coordinate names the pixel's centre.
    Object.entries({ cx: u + 0.5, cy: v + 0.5, r, class: kind, "stroke-width": size / 3 }).forEach(([k, x]) => c.setAttribute(k, x));
    return c;
  };
  svg.replaceChildren(...(item.footsteps || []).map(([u, v]) => circle(u, v, size, "footstep")),
                      ...(item.prompts || []).map(([u, v]) => circle(u, v, size * 2, "prompt")));
}

function prefetch() {
  for (const item of shown.slice(current + 1, current + 1 + PREFETCH)) {
    if ("reason" in item) continue;
    for (const folder of item.mask ? ["images", "masks", "labels"] : ["images", "labels"]) {
      new Image().src = imageUrl(folder, item.id);
    }
  }
}

function counts() {
  const made = data.samples.map((s) => decisions[s.id]);
  const kept = made.filter((d) => d === "kept").length, rejected = made.filter((d) => d === "rejected").length;
  $("counts").textContent = `${made.length} samples · ${kept} kept · ${rejected} rejected · `
    + `${made.length - kept - rejected} to review · ${data.skipped.length} skipped frames`;
}

function decide(decision) {
  const item = shown[current];
  if (!item || "reason" in item) return;
  const before = decisions[item.id];
  decisions[item.id] = decision;
  show(current + 1);
  saving = saving.then(async () => {
    const response = await fetch("api/decision", {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ id: item.id, decision }),
    }).catch((error) => ({ ok: false, statusText: error.message }));
    const reason = response.ok ? "" : ((await response.json?.().catch(() => null))?.error || response.statusText);
    $("status").className = response.ok ? "" : "error";
    $("status").textContent = response.ok ? `saved: ${item.id} ${decision}` : `not saved (${reason}): ${item.id}`;
    if (!response.ok) {
      if (before) decisions[item.id] = before; else delete decisions[item.id];
      show(current);
    }
  });
}

const KEYS = {
  ArrowRight: () => show(current + 1), ArrowDown: () => show(current + 1),
  ArrowLeft: () => show(current - 1), ArrowUp: () => show(current - 1),
  r: () => decide("rejected"), k: () => decide("kept"),
};

document.addEventListener("keydown", (event) => {
  if (event.target.matches("input, select")) {
    if (event.key === "Enter" || event.key === "Escape") event.target.blur();
    return;
  }
  const action = KEYS[event.key];
  if (action && !event.ctrlKey && !event.metaKey && !event.altKey) {
    event.preventDefault();
    action();
  }
});
$("show").addEventListener("change", () => { filter(); $("show").blur(); });
["low", "high"].forEach((id) => $(id).addEventListener("input", filter));
$("reject").addEventListener("click", () => decide("rejected"));
$("keep").addEventListener("click", () => decide("kept"));
load();
