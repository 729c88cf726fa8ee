// sgnav dashboard entry point: routes the URL hash to a view. Reads only the public API
// (see api.js); no external requests, no framework.
//   #/                 sessions (live and recent)
//   #/fleet            fleet and LLM plots
//   #/sessions/{id}    one session, live or closed

import { clearNotices } from './dom.js';
import { sessionsView } from './sessions.js';
import { fleetView } from './fleet.js';
import { sessionView } from './session/view.js';

let stopView = null;

function route() {
  if (stopView) stopView();
  stopView = null;
  clearNotices();
  const m = /^#\/sessions\/([^/]+)\/?$/.exec(location.hash);
  if (m) {
    let id;
    try {
      id = decodeURIComponent(m[1]);
    } catch (_) {
      id = m[1];
    }
    stopView = sessionView(id);
  } else if (/^#\/fleet\/?$/.test(location.hash)) {
    stopView = fleetView();
  } else {
    stopView = sessionsView();
  }
  window.scrollTo(0, 0);
}

window.addEventListener('hashchange', route);
route();
