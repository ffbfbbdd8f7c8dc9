// teachd dashboard: redraw the page's live part when the tenant's activity changes (no reload).
// Polls GET /v1/activity (one aggregate query) every 2 s; when its token differs from the page's, fetches the page
// again and swaps <main>, so filters, sort and scroll position stay. Sends nothing but the session cookie.
(function () {
  "use strict";
  window.teachdLoadedAt = window.teachdLoadedAt || Date.now();  // a reload would reset it (the browser tests read it)
  const body = document.body;
  let token = body.dataset.activity;
  if (!token) return;
  const status = document.getElementById("live-status");
  let busy = false;
  async function tick() {
    if (busy || document.hidden) return;
    busy = true;
    try {
      const r = await fetch("/v1/activity", {credentials: "same-origin", cache: "no-store"});
      if (!r.ok) throw new Error(String(r.status));
      const now = (await r.json()).token;
      if (now !== token) {
        const page = await fetch(location.href, {credentials: "same-origin", cache: "no-store"});
        const doc = new DOMParser().parseFromString(await page.text(), "text/html");
        const fresh = doc.getElementById("live");
        const focused = document.activeElement && document.activeElement.closest("form");
        if (fresh && !focused) {  // never redraw under a person typing into a form
          document.getElementById("live").replaceWith(fresh);
          token = now;
        }
      }
      if (status) status.classList.remove("stale");
    } catch (e) {
      if (status) status.classList.add("stale");
    } finally {
      busy = false;
    }
  }
  setInterval(tick, 2000);
})();
