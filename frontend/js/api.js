// The only module that talks to the server. Errors become ApiError with the server's
// one-line `detail` message, which the views show as text.

const TOKEN_KEY = "camsensor.apiToken";

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

export function getToken() {
  try { return localStorage.getItem(TOKEN_KEY) || ""; } catch { return ""; }
}
export function setToken(token) {
  try { token ? localStorage.setItem(TOKEN_KEY, token) : localStorage.removeItem(TOKEN_KEY); } catch { /* private mode */ }
}

function authHeaders() {
  const token = getToken();
  return token ? { Authorization: `Bearer ${token}` } : {};
}

/** A URL the browser fetches itself (<img>, downloads): the token goes in the query. */
export function withToken(url) {
  const token = getToken();
  if (!token) return url;
  return url + (url.includes("?") ? "&" : "?") + "access_token=" + encodeURIComponent(token);
}

function unauthorized() {
  window.dispatchEvent(new CustomEvent("camsensor:unauthorized"));
}

async function errorMessage(res) {
  try {
    const body = await res.json();
    if (typeof body.detail === "string") return body.detail;
    return JSON.stringify(body.detail ?? body);
  } catch {
    return `${res.status} ${res.statusText}`;
  }
}

// A direct link to a finished analysis carries its first screen's data in the HTML
// (camsensor/api/page_data.py): the first GET of each of those URLs is answered from it, without
// a request. It describes the page as it was served, so it serves the first view only.
let pageData = (() => {
  const tag = document.getElementById("page-data");
  if (!tag) return null;
  try { return new Map(Object.entries(JSON.parse(tag.textContent))); } catch { return null; } finally { tag.remove(); }
})();

/** The data served with the page is for the first view only: later views ask the server. */
export function dropPageData() { pageData = null; }

async function request(method, path, body) {
  if (method === "GET" && pageData?.has(path)) {
    const value = pageData.get(path);
    pageData.delete(path);
    return value;
  }
  const init = { method, headers: { ...authHeaders() } };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(path, init);
  } catch {
    throw new ApiError(0, "the server cannot be reached: is `camsensor serve` running?");
  }
  if (res.status === 401) unauthorized();
  if (!res.ok) throw new ApiError(res.status, await errorMessage(res));
  return res.status === 204 ? null : res.json();
}

const get = (p) => request("GET", p);
const post = (p, b) => request("POST", p, b ?? {});
const patch = (p, b) => request("PATCH", p, b);
const del = (p) => request("DELETE", p);

export const api = {
  health: () => get("/api/health"),
  executor: () => get("/api/executor"),
  // projects
  projects: () => get("/api/projects"),
  project: (id) => get(`/api/projects/${id}`),
  createProject: (name, notes = "") => post("/api/projects", { name, notes }),
  updateProject: (id, changes) => patch(`/api/projects/${id}`, changes),
  deleteProject: (id) => del(`/api/projects/${id}`),
  // sessions
  sessions: (projectId) => get(`/api/projects/${projectId}/sessions`),
  session: (id) => get(`/api/sessions/${id}`),
  createSession: (projectId, body) => post(`/api/projects/${projectId}/sessions`, body),
  updateSession: (id, changes) => patch(`/api/sessions/${id}`, changes),
  deleteSession: (id) => del(`/api/sessions/${id}`),
  // images
  images: (sessionId) => get(`/api/sessions/${sessionId}/images`),
  image: (id) => get(`/api/images/${id}`),
  setExcluded: (id, excluded) => patch(`/api/images/${id}`, { excluded }),
  setExcludedMany: (projectId, imageIds, excluded) => patch(`/api/projects/${projectId}/images`, { image_ids: imageIds, excluded }),
  deleteImage: (id) => del(`/api/images/${id}`),
  imageFileUrl: (id) => withToken(`/api/images/${id}/file`),
  /** A JPEG any browser shows (TIFF, 16-bit, PGM, alpha too); size 0 = native; corners drawn if asked. */
  previewUrl: (id, size = 320, corners = false) => withToken(`/api/images/${id}/preview?size=${size}${corners ? "&corners=true" : ""}`),
  duplicates: (projectId) => get(`/api/projects/${projectId}/duplicates`),
  // coverage and measured distances
  projectCoverage: (projectId) => get(`/api/projects/${projectId}/coverage`),
  sessionCoverage: (sessionId) => get(`/api/sessions/${sessionId}/coverage`),
  splitSession: (sessionId, body) => post(`/api/sessions/${sessionId}/split`, body),
  // analyses
  analyses: (projectId) => get(`/api/projects/${projectId}/analyses`),
  analysis: (id) => get(`/api/analyses/${id}`),
  startAnalysis: (projectId, options) => post(`/api/projects/${projectId}/analyses`, options),
  cancelAnalysis: (id) => post(`/api/analyses/${id}/cancel`),
  rerunAnalysis: (id) => post(`/api/analyses/${id}/rerun`),
  // results
  result: (id) => get(`/api/analyses/${id}/result`),
  residuals: (id, image) => get(`/api/analyses/${id}/residuals` + (image != null ? `?image=${encodeURIComponent(image)}` : "")),
  group: (id, index) => get(`/api/analyses/${id}/groups/${index}`),
  rangePlot: (id) => get(`/api/analyses/${id}/range-plot`),
  compare: (a, b) => get(`/api/compare?a=${encodeURIComponent(a)}&b=${encodeURIComponent(b)}`),
  /** "Check a camera": a session's photos judged against this analysis' sensor model (409 while detecting). */
  check: (id, sessionId) => get(`/api/analyses/${id}/check?session=${encodeURIComponent(sessionId)}`),
  modelUrl: (id, format, params = {}) => withToken(`/api/analyses/${id}/model?format=${encodeURIComponent(format)}` +
    Object.entries(params).filter(([, v]) => v !== "" && v != null).map(([k, v]) => `&${k}=${encodeURIComponent(v)}`).join("")),
  exportSupport: (id) => get(`/api/analyses/${id}/export-support`),
  truth: (id) => get(`/api/analyses/${id}/truth`),
  reportUrl: (id) => withToken(`/api/analyses/${id}/report`),
  // rigs (api/rigs.py): rig sessions, and a rig analysis' views and files
  createRigSession: (projectId, body) => post(`/api/projects/${projectId}/rig-sessions`, body),
  rigSession: (sessionId) => get(`/api/sessions/${sessionId}/rig`),
  rig: (id) => get(`/api/analyses/${id}/rig`),
  rigCameraResult: (id, camera) => get(`/api/analyses/${id}/rig/cameras/${encodeURIComponent(camera)}/result`),
  rigCameraResiduals: (id, camera) => get(`/api/analyses/${id}/rig/cameras/${encodeURIComponent(camera)}/residuals`),
  rigCameraRangePlot: (id, camera) => get(`/api/analyses/${id}/rig/cameras/${encodeURIComponent(camera)}/range-plot`),
  rigModelUrl: (id, format, file) => withToken(`/api/analyses/${id}/rig/model?format=${encodeURIComponent(format)}`
    + (file ? `&file=${encodeURIComponent(file)}` : "")),
  // live capture
  capturePlan: (body) => post("/api/capture/plan", body),
  captureShare: (url) => get(`/api/capture/share?url=${encodeURIComponent(url)}`),
  // SLAM simulations
  simulations: () => get("/api/simulations"),
  simulation: (id) => get(`/api/simulations/${id}`),
  startSimulation: (body) => post("/api/simulations", body),
  cancelSimulation: (id) => post(`/api/simulations/${id}/cancel`),
  simulationResult: (id) => get(`/api/simulations/${id}/result`),
};

/**
 * Upload one file (an image or a zip) with progress. One request per file gives a
 * progress bar and a result per file. Resolves to the server's UploadResult.
 */
export function uploadFile(sessionId, file, onProgress, { rig = false, camera = null } = {}) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    // a rig session's files go to /rig-images, an image under its camera's folder (api/rigs.py)
    xhr.open("POST", `/api/sessions/${sessionId}/${rig ? "rig-images" : "images"}`);
    for (const [k, v] of Object.entries(authHeaders())) xhr.setRequestHeader(k, v);
    xhr.responseType = "json";
    xhr.upload.onprogress = (e) => { if (e.lengthComputable && onProgress) onProgress(e.loaded / e.total); };
    xhr.onload = () => {
      if (xhr.status === 401) unauthorized();
      if (xhr.status >= 200 && xhr.status < 300) resolve(xhr.response);
      else {
        const detail = xhr.response && typeof xhr.response.detail === "string" ? xhr.response.detail : `${xhr.status} ${xhr.statusText}`;
        reject(new ApiError(xhr.status, detail));
      }
    };
    xhr.onerror = () => reject(new ApiError(0, "the upload failed: the connection to the server was lost"));
    const form = new FormData();
    form.append("files", file, camera ? `${camera}/${file.name}` : file.name);
    xhr.send(form);
  });
}

/** One live-capture preview frame (a JPEG blob) for detection: {busy, retryAfterS} when the workers are full. */
export async function captureFrame(query, blob) {
  let res;
  try {
    res = await fetch(`/api/capture/frame?${new URLSearchParams(query)}`,
      { method: "POST", body: blob, headers: { "Content-Type": blob.type || "image/jpeg", ...authHeaders() } });
  } catch {
    throw new ApiError(0, "the server cannot be reached: is `camsensor serve` running?");
  }
  if (res.status === 401) unauthorized();
  if (res.status === 503) return { busy: true, retryAfterS: +res.headers.get("Retry-After") || 1 };
  if (!res.ok) throw new ApiError(res.status, await errorMessage(res));
  return res.json();
}
