// Browser test of the dashboard with authentication on, run by tests/dashboard.rs:
//
//   node auth.mjs BASE_URL SESSION_ID VIEWER_KEY
//
// The page must ask for a key when the service answers 401, keep the one typed for the
// tab (sessionStorage), send it as a header, open the session's event stream with a
// ticket (never with the key in a URL) and show a decision that arrives on it, and tell
// a viewer that the LLM pool's details are for admins. Protocol with the Rust test:
//   LIVE -> (the test posts one frame as the robot) POSTED ; exit 0 on success.

import { rmSync } from 'node:fs';
import { CheckFailed, ask, check, closeInput, launch, loadChromium, log, waitFor } from './lib.mjs';

const [base, sessionId, key] = process.argv.slice(2);
if (!base || !sessionId || !key) {
  console.error('usage: node auth.mjs BASE_URL SESSION_ID VIEWER_KEY');
  process.exit(2);
}

const chromium = await loadChromium();

const watchdog = setTimeout(() => {
  console.error('FAIL: the auth script ran for more than 3 minutes');
  process.exit(1);
}, 180_000);

let context;
let userDataDir;
let failed = false;
const urls = [];
const pageErrors = [];
try {
  ({ context, userDataDir } = await launch(chromium));
  const page = context.pages()[0] ?? (await context.newPage());
  page.on('pageerror', (e) => pageErrors.push(`uncaught: ${e.message}`));
  page.on('request', (r) => urls.push(r.url()));

  await page.goto(`${base}/`, { waitUntil: 'domcontentloaded' });
  await waitFor(page, 'the key form', () => !document.querySelector('#key-form').hidden);
  const why = await page.locator('#key-why').innerText();
  check(/API key/.test(why), `the form says why: "${why}"`);
  await page.locator('#key-input').fill(key);
  await Promise.all([page.waitForEvent('load'), page.locator('#key-form button[type=submit]').click()]);
  const row = `#sessions-table tr[data-session-id="${sessionId}"]`;
  await waitFor(page, 'the session row with the key', (sel) => !!document.querySelector(sel), row);
  check(await page.locator('#key-form').isHidden(), 'the form is gone once the key works');
  const kept = await page.evaluate(() => sessionStorage.getItem('sgnav.api_key'));
  check(kept === key, 'the key is kept for the tab');

  await page.goto(`${base}/#/sessions/${encodeURIComponent(sessionId)}`);
  await waitFor(page, 'the live event stream', () => document.querySelector('#conn')?.dataset.state === 'live');
  await ask('LIVE', 'POSTED');
  await waitFor(page, 'the decision that came on the stream', () => !document.querySelector('#decision-body').hidden);
  log('the session page is live through a ticket and shows the decision');

  await page.goto(`${base}/#/fleet`);
  await waitFor(page, "the note that the LLM pool's details are for admins", () => !document.querySelector('#llm-forbidden').hidden);

  check(urls.some((u) => u.includes('/events?ticket=')), 'the event stream was opened with a ticket');
  const leaked = urls.filter((u) => u.includes(key));
  check(leaked.length === 0, `the key appears in no URL: ${leaked.join(', ')}`);
  check(pageErrors.length === 0, `no errors in the page: ${pageErrors.join('; ')}`);
} catch (e) {
  failed = true;
  console.error(e instanceof CheckFailed ? `FAIL: ${e.message}` : `FAIL: ${e.stack || e}`);
  if (pageErrors.length) console.error(`errors in the page:\n  ${pageErrors.join('\n  ')}`);
} finally {
  clearTimeout(watchdog);
  closeInput();
  if (context) await context.close().catch(() => {});
  if (userDataDir) rmSync(userDataDir, { recursive: true, force: true });
}
process.exit(failed ? 1 : 0);
