// The viewer in a real headless browser (Debian's Chromium, software WebGL): the page served by
// twinsert-server itself, driven and checked from outside over the JSON-lines port. Run by ctest
// (viewer_browser); TWINSERT_SERVER names the server binary, TWINSERT_ARTIFACTS where the
// screenshot goes.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, test } from 'node:test';

import { LineClient, launchBrowser, startServer, stopServer, waitInPage } from './harness.mjs';

const RATE_HZ = 30;
const ARTIFACTS = process.env.TWINSERT_ARTIFACTS || '.';

let server;
let client;
let browser;
let page;
const consoleErrors = [];

// The twin's test scene for an insertion: the square peg held at its pre-assembly pose.
async function startInsertion() {
  const scene = await client.call('scene.reset', { scenario: 'insertion', seed: 3, arm: 'right' });
  const goal = { approach_distance_m: scene.insertion.approach_distance_m, insertion_depth_m: scene.insertion.insertion_depth_m };
  return client.call('insert', { arm: 'right', goal });
}

before(async () => {
  // Paced to the wall clock, as a cell is: the stream then shows motion as it happens.
  server = await startServer(['--realtime']);
  client = await LineClient.connect(server.port);
  browser = await launchBrowser();
  page = await browser.newPage({ viewport: { width: 1280, height: 720 } });
  page.on('console', (m) => {
    if (m.type() === 'error') consoleErrors.push(m.text());
  });
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  await page.goto(`${server.url}?rate=${RATE_HZ}`);
  await waitInPage(page, () => window.twinsertViewer?.ready || window.twinsertViewer?.errors.length, null, 15000,
    'the page did not start');
});

after(async () => {
  if (page) await page.screenshot({ path: path.join(ARTIFACTS, 'viewer_screenshot.png') }).catch(() => {});
  if (browser) await browser.close();
  if (client) client.close();
  if (server) await stopServer(server);
});

test('the page starts: WebGL is up and both arms have their joint count', async () => {
  const state = await page.evaluate(() => {
    const v = window.twinsertViewer;
    return { errors: v.errors, webgl: v.view.webgl(), left: v.view.jointCount('left'), right: v.view.jointCount('right'),
      frames: v.view.framesRendered };
  });
  assert.deepEqual(state.errors, []);
  assert.match(state.webgl.version, /WebGL/);
  assert.ok(state.webgl.renderer.length > 0);
  assert.equal(state.left, 6);
  assert.equal(state.right, 6);
  assert.ok(state.frames > 0, 'no frame was drawn');
});

test('during an insert the joints follow cell.state, the phase label changes and the plot gains samples', async (t) => {
  const job = await startInsertion();
  await waitInPage(page, (id) => window.twinsertViewer.activeJob === id, job.id, 5000, 'the page never saw the job');
  const phases = new Set();
  let followChecks = 0;
  let samples = 0;
  for (;;) {
    // A state read from outside: the page must draw one at least as new within one stream period
    // (plus the loopback and a render; the bound is loose against a loaded machine, not the goal).
    const outside = await client.call('cell.state');
    const drawn = await waitInPage(page, (t) => {
      const v = window.twinsertViewer;
      if (!v.lastState || v.lastState.time_s < t) return null;
      return { q: v.lastState.arms.right.q, drawnQ: v.view.drawnJointAngles('right'), phase: document.getElementById('phase').textContent,
        samples: v.plots.sampleCount, activeJob: v.activeJob };
    }, outside.time_s, 1000 / RATE_HZ + 1000, 'the page fell behind the stream');
    assert.deepEqual(drawn.drawnQ, drawn.q, 'the arm drawn is not the state received');
    followChecks++;
    phases.add(drawn.phase);
    const status = await client.call('job.status', { id: job.id });
    const running = status.state === 'queued' || status.state === 'running';
    if (running) samples = Math.max(samples, drawn.samples);
    if (!running) break;
  }
  t.diagnostic(`${followChecks} follow checks, phases seen ${[...phases].join(' > ')}, ${samples} samples while running`);
  assert.ok(followChecks >= 3, `only ${followChecks} checks while the job ran`);
  const phaseChanges = await page.evaluate(() => window.twinsertViewer.phaseChanges);
  assert.ok(phases.size >= 2 || phaseChanges >= 2, `the phase label did not change (${[...phases]})`);
  const final = await waitInPage(page, () => window.twinsertViewer.traceDone && window.twinsertViewer.plots.sampleCount,
    null, 5000, 'the trace never completed');
  const trace = await client.call('job.trace', { id: job.id, limit: 1 });
  assert.equal(final, trace.total, 'the plot does not hold the whole trace');
  assert.ok(samples > 0, 'no sample reached the plot while the job ran');
  assert.ok(final > samples, 'the plot did not gain samples after those');
});

test('cancel from the page cancels the job', async () => {
  const job = await startInsertion();
  await waitInPage(page, (id) => window.twinsertViewer.activeJob === id && !document.getElementById('cancel').disabled,
    job.id, 5000, 'the cancel button never armed');
  await page.click('#cancel');
  const done = await client.call('job.wait', { id: job.id, timeout_s: 10 });
  assert.equal(done.state, 'cancelled');
});

test('no error reached the page or its console', async () => {
  assert.deepEqual(await page.evaluate(() => window.twinsertViewer.errors), []);
  assert.deepEqual(consoleErrors, []);
});

// Last: the failed reconnects in between are console errors of their own.
test('the page reconnects to a server restarted on its address, and follows the new one', async () => {
  const oldCycle = await page.evaluate(() => window.twinsertViewer.lastState.cycle);
  const httpPort = Number(new URL(server.url).port);
  client.close();
  await stopServer(server);
  await waitInPage(page, () => /reconnecting/.test(document.getElementById('status').textContent), null, 5000,
    'the page did not notice the server stopping');
  server = await startServer(['--realtime'], httpPort);
  client = await LineClient.connect(server.port);
  const state = await waitInPage(page, () => {
    const v = window.twinsertViewer;
    return v.connections === 2 && v.lastStateConnection === 2 &&
      { cycle: v.lastState.cycle, status: document.getElementById('status').textContent };
  }, null, 10000, 'the page did not reconnect');
  assert.equal(state.status, 'connected');
  assert.ok(state.cycle < oldCycle, `cycle ${state.cycle}: not the new server's (the old one was at ${oldCycle})`);
  const outside = await client.call('cell.state');
  await waitInPage(page, (cycle) => window.twinsertViewer.lastState.cycle >= cycle, outside.cycle, 5000,
    'the page does not follow the new server\'s stream');
});
