// The participant's side of an attend study. No framework, no build step.
//
// Display timing: each image is decoded before its timer starts, goes up in a
// requestAnimationFrame callback, and comes down in the first later callback at or past
// the display time (less half a frame, so the error is at most half a frame either way).
// The timestamps of those two callbacks give the display time stored with the answer.
"use strict";

const STORAGE_KEY = "attend-study-participant";
const $ = (id) => document.getElementById(id);
let study = null;

function show(id) {
  for (const page of document.querySelectorAll(".page")) page.hidden = page.id !== id;
  $("stage").hidden = true;
}

async function api(method, url, body) {
  for (;;) {
    let response;
    try {
      response = await fetch(url, {
        method,
        headers: body === undefined ? {} : { "Content-Type": "application/json" },
        body: body === undefined ? undefined : JSON.stringify(body),
      });
    } catch (e) {
      await failure("The server cannot be reached (" + e.message + ").");
      continue;
    }
    const data = await response.json().catch(() => ({}));
    if (response.ok || response.status === 404 || response.status === 409) {
      return { status: response.status, data };
    }
    await failure(data.error || "HTTP " + response.status);
  }
}

function failure(message) {
  show("failure");
  $("failure-text").textContent = message;
  return new Promise((resolve) => { $("retry").onclick = resolve; });
}

function clicked(button) {
  return new Promise((resolve) => { button.onclick = () => { button.onclick = null; resolve(); }; });
}

function submitted(form) {
  return new Promise((resolve) => {
    form.onsubmit = (e) => { e.preventDefault(); form.onsubmit = null; resolve(); };
  });
}

function nextFrame() {
  return new Promise((resolve) => requestAnimationFrame(resolve));
}

async function waitMs(ms) {
  const start = await nextFrame();
  for (;;) {
    const now = await nextFrame();
    if (now - start >= ms) return;
  }
}

async function display(url, position) {
  const img = new Image();
  img.alt = "";
  img.src = url;
  const decodeStart = performance.now();
  await img.decode();
  const decodeMs = performance.now() - decodeStart;
  // Show the image at its own pixel size (one image pixel per device pixel) when it fits.
  img.style.width = img.naturalWidth / window.devicePixelRatio + "px";
  img.style.height = img.naturalHeight / window.devicePixelRatio + "px";
  for (const page of document.querySelectorAll(".page")) page.hidden = true;
  const stage = $("stage");
  const fixation = $("fixation");
  stage.hidden = false;
  fixation.hidden = false;
  await waitMs(study.fixation_ms);
  await api("POST", `/api/participants/${participant}/exposures/${position}`, {});
  const shownAt = await nextFrame();
  fixation.hidden = true;
  stage.appendChild(img);
  let frames = 1;
  let last = shownAt;
  let interval = 1000 / 60;
  for (;;) {
    const now = await nextFrame();
    interval = now - last;
    last = now;
    if (now - shownAt >= study.display_ms - interval / 2) {
      img.remove();
      stage.hidden = true;
      return { display_ms: now - shownAt, frames, decode_ms: decodeMs };
    }
    frames += 1;
  }
}

let participant = null;

async function trial(position, state) {
  const timing = await display(state.images[position - 1], position);
  let count = null;
  if (study.task === "count") {
    show("count");
    $("count-question").textContent = `How many ${study.object} did you count?`;
    const input = $("count-input");
    input.value = "";
    input.focus();
    await submitted($("count-form"));
    count = Number.parseInt(input.value, 10);
  }
  return api("POST", `/api/participants/${participant}/trials/${position}`, { count, ...timing });
}

async function questionnaire() {
  show("questionnaire");
  await submitted($("q-form"));
  const radio = (name) => document.querySelector(`input[name=${name}]:checked`).value;
  const age = $("age").value === "" ? null : Number.parseInt($("age").value, 10);
  return api("POST", `/api/participants/${participant}/questionnaire`, {
    age,
    sex: $("sex").value,
    cg_experience: $("cg").value,
    noticed: radio("noticed"),
    better: radio("better"),
    quality_first: Number.parseInt($("quality-first").value, 10),
    quality_second: Number.parseInt($("quality-second").value, 10),
    remarks: $("remarks").value,
  });
}

async function forced(position, state) {
  const pair = state.forced[position - 1];
  const left = $("left-image");
  const right = $("right-image");
  left.src = pair.left;
  right.src = pair.right;
  await Promise.all([left.decode(), right.decode()]);
  $("forced-question").textContent =
    position === 1 ? "Which of these two images did you see first?" : "Which of these two images did you see second?";
  show("forced");
  const side = await new Promise((resolve) => {
    $("choose-left").onclick = () => resolve("left");
    $("choose-right").onclick = () => resolve("right");
  });
  $("choose-left").onclick = null;
  $("choose-right").onclick = null;
  return api("POST", `/api/participants/${participant}/forced/${position}`, { side });
}

async function run(state) {
  for (;;) {
    let reply;
    if (state.stage === "trial") reply = await trial(state.position, state);
    else if (state.stage === "questionnaire") reply = await questionnaire();
    else if (state.stage === "forced") reply = await forced(state.position, state);
    else break;
    // 409: answered already (a retry after a lost reply): take the server's state.
    if (reply.status === 409 || reply.status === 404) {
      reply = await api("GET", `/api/participants/${participant}`);
      if (reply.status === 404) return start();
    }
    state = reply.data;
  }
  localStorage.removeItem(STORAGE_KEY);
  show("done");
}

async function start() {
  show("consent");
  $("title").textContent = study.title;
  document.title = study.title;
  $("consent-text").textContent = study.consent;
  const agree = $("agree");
  agree.onchange = () => { $("start").disabled = !agree.checked; };
  await clicked($("start"));
  const created = await api("POST", "/api/participants", {
    consent: true,
    screen: { width: screen.width, height: screen.height, pixel_ratio: window.devicePixelRatio },
  });
  participant = created.data.id;
  localStorage.setItem(STORAGE_KEY, participant);
  const state = await api("GET", `/api/participants/${participant}`);
  await instructions(false);
  return run(state.data);
}

async function instructions(resumed) {
  show("instructions");
  $("instruction-text").textContent = study.instruction;
  $("resume-note").hidden = !resumed;
  await clicked($("begin"));
}

async function main() {
  study = (await api("GET", "/api/study")).data;
  const saved = localStorage.getItem(STORAGE_KEY);
  if (saved) {
    const state = await api("GET", `/api/participants/${saved}`);
    if (state.status === 200 && state.data.stage !== "done") {
      participant = saved;
      if (state.data.stage === "trial") await instructions(true);
      return run(state.data);
    }
    localStorage.removeItem(STORAGE_KEY);
  }
  return start();
}

main();
