// The viewer's benchmark (docs/benchmarks.md, "Viewer"), run by scripts/run-benchmarks.sh:
//   1. first frame: from navigation to the page drawn with both arms (median of 5 loads);
//   2. rendering while a job runs: frames per second of one page at a 60 Hz stream while the twin,
//      unpaced, runs the whole manifold job (plan, execute, 15 pegs in contact) on this machine;
//   3. state-to-pixel latency: a state message's arrival to the frame that drew it, plus half the
//      WebSocket round trip, plus the snapshot's age (at most one 8 ms control cycle);
//   4. the control loop with 4 pages open at 30 and 60 Hz: missed cycles of the paced twin over insertions,
//      against none open, and with the loop thread at SCHED_FIFO priority (--realtime-priority, as
//      on a physical cell; root only).
// Usage: TWINSERT_SERVER=build/server/twinsert-server node viewer/bench/viewer_bench.mjs [OUT.json]
import fs from 'node:fs';

import { LineClient, launchBrowser, startServer, stopServer, waitInPage } from '../tests/harness.mjs';

const CONTROL_PERIOD_MS = 8;

function median(values) {
  const s = [...values].sort((a, b) => a - b);
  return s.length ? s[Math.floor(s.length / 2)] : NaN;
}

async function openPage(browser, url, rate) {
  const page = await browser.newPage({ viewport: { width: 1280, height: 720 } });
  const t0 = Date.now();
  await page.goto(`${url}?rate=${rate}`);
  await waitInPage(page, () => window.twinsertViewer?.ready && window.twinsertViewer.view.framesRendered > 0, null,
    30000, 'the page did not start');
  return { page, firstFrameMs: Date.now() - t0 };
}

async function firstFrame(browser, url) {
  const times = [];
  for (let i = 0; i < 5; ++i) {
    const { page, firstFrameMs } = await openPage(browser, url, 30);
    times.push(firstFrameMs);
    await page.close();
  }
  return { first_frame_ms_median: median(times), first_frame_ms: times };
}

async function renderingDuringJob(browser, server) {
  const client = await LineClient.connect(server.port);
  const { page } = await openPage(browser, server.url, 60);
  await client.call('scene.reset', { scenario: 'table', assembly: 'manifold', seed: 4 });
  const job = await client.call('assemble', { assembly: 'manifold', options: { seed: 4 }, include_steps: false });
  const fps = [];
  const latencies = [];
  for (;;) {
    await new Promise((r) => setTimeout(r, 1000));
    const sample = await page.evaluate(() => ({ fps: window.twinsertViewer.view.fps() }));
    fps.push(sample.fps);
    const status = await client.call('job.status', { id: job.id });
    if (status.state !== 'queued' && status.state !== 'running') break;
  }
  const inPage = await page.evaluate(async () => {
    const v = window.twinsertViewer;
    const rtt = [];
    for (let i = 0; i < 50; ++i) {
      const t = performance.now();
      await v.rpc.call('server.info');
      rtt.push(performance.now() - t);
    }
    return { receiveToFrame: v.view.latencies, rtt };
  });
  latencies.push(...inPage.receiveToFrame);
  await page.close();
  client.close();
  const receiveToFrame = median(latencies);
  const halfRtt = median(inPage.rtt) / 2;
  return {
    job_seconds: fps.length,
    fps_median: median(fps),
    fps_min: Math.min(...fps),
    receive_to_frame_ms_median: receiveToFrame,
    websocket_rtt_ms_median: median(inPage.rtt),
    state_to_pixel_ms_median_bound: receiveToFrame + halfRtt + CONTROL_PERIOD_MS,
  };
}

// Missed cycles of the paced twin while insert jobs run (counted from each job's start to its end:
// scene.reset builds its scene on the loop thread between cycles, and is left out), with `count`
// pages open at `rate` Hz.
async function pagesOpen(browser, count, rate, serverArgs) {
  const server = await startServer(['--realtime', ...serverArgs]);
  const client = await LineClient.connect(server.port);
  const pages = [];
  for (let i = 0; i < count; ++i) pages.push((await openPage(browser, server.url, rate)).page);
  let jobs = 0;
  let cycles = 0;
  let missed = 0;
  let maxWorkS = 0;
  const t0 = Date.now();
  while (Date.now() - t0 < 20000) {
    const scene = await client.call('scene.reset', { scenario: 'insertion', seed: jobs, arm: 'right' });
    const goal = { approach_distance_m: scene.insertion.approach_distance_m, insertion_depth_m: scene.insertion.insertion_depth_m };
    const job = await client.call('insert', { arm: 'right', goal });
    const done = await client.call('job.wait', { id: job.id, timeout_s: 60 });
    cycles += done.result.cycles;
    missed += done.result.missed_cycles;
    jobs++;
  }
  maxWorkS = (await client.call('cell.state')).max_cycle_work_s;
  const fps = await Promise.all(pages.map((p) => p.evaluate(() => window.twinsertViewer.view.fps())));
  for (const p of pages) await p.close();
  client.close();
  await stopServer(server);
  return {
    pages: count,
    server_args: serverArgs.join(' '),
    stream_hz: rate,
    insert_jobs: jobs,
    job_cycles: cycles,
    missed_cycles: missed,
    max_cycle_work_ms_whole_run: maxWorkS * 1000,
    fps_per_page_at_end: fps,
  };
}

const browser = await launchBrowser();
const server = await startServer();
const results = { machine: `${(await import('node:os')).cpus().length} cores` };
results.first_frame = await firstFrame(browser, server.url);
results.during_job = await renderingDuringJob(browser, server);
await stopServer(server);
results.control_loop = [];
for (const [count, rate, args] of [[0, 30, []], [4, 30, []], [4, 60, []], [4, 60, ['--realtime-priority', '10']]]) {
  results.control_loop.push(await pagesOpen(browser, count, rate, args));
}
await browser.close();
const text = JSON.stringify(results, null, 2);
console.log(text);
if (process.argv[2]) fs.writeFileSync(process.argv[2], text + '\n');
