// The page: connects to the server that serves it, draws the cell live, shows the job queue and
// the active job's stage and insertion phase, plots the insertion. Every button calls the same
// JSON-RPC methods a remote client would (docs/protocol.md). window.twinsertViewer exposes what
// the browser test (viewer/tests) and the benchmark read.
import { RpcClient } from './rpc.js';
import { CellView } from './cell_view.js';
import { TracePlots } from './trace_plots.js';

const params = new URLSearchParams(location.search);
const STATE_RATE_HZ = Math.min(125, Math.max(1, Number(params.get('rate')) || 30));
const TRACE_POLL_MS = 200;
const PLOT_REDRAW_MS = 100;
const TRACE_PAGE = 1000;
const RECONNECT_MS = 1000;

const $ = (id) => document.getElementById(id);

class Viewer {
  constructor() {
    this.rpc = new RpcClient(`ws://${location.host}/rpc`);
    this.view = new CellView($('cell'));
    this.plots = new TracePlots($('plots'), Math.max(360, $('plots').clientWidth - 10));
    this.info = null;
    this.activeJob = null;
    this.traceJob = null;  // the job whose trace the plots show
    this.traceDone = true;
    this.lastState = null;
    this.stateCount = 0;
    this.phaseChanges = 0;
    this.errors = [];
    this.ready = false;
    this.connections = 0;  // successful connects: 1, then one more per reconnect
  }

  async start() {
    this.rpc.addEventListener('cell.state', (e) => this.onState(e.detail));
    this.rpc.addEventListener('job.event', (e) => this.onJobEvent(e.detail));
    this.rpc.addEventListener('close', (e) => this.onClose(e.detail));
    await this.connect();
    const [describe, urdf] = await Promise.all([
      this.rpc.call('cell.describe'),
      fetch('/assets/robots/ur3_2f85.urdf').then((r) => {
        if (!r.ok) throw new Error(`the robot model: HTTP ${r.status}`);
        return r.text();
      }),
    ]);
    this.describe = describe;
    this.fillChoices(describe);
    this.view.build(describe, urdf);
    await this.follow();
    this.bindButtons();
    setInterval(() => this.plots.redraw(), PLOT_REDRAW_MS);
    setInterval(() => this.pollTrace(), TRACE_POLL_MS);
    setInterval(() => this.updateStats(), 500);
    this.ready = true;
    document.body.dataset.ready = 'true';
  }

  fillChoices(describe) {
    const fill = (select, values, chosen) => {
      select.replaceChildren(...values.map((v) => new Option(v, v, v === chosen, v === chosen)));
    };
    fill($('assembly'), describe.assemblies, 'manifold');
    fill($('strategy'), describe.strategies, describe.strategies[0]);
  }

  setStatus(text) {
    $('status').textContent = text;
  }

  report(error) {
    this.errors.push(String(error.message || error));
    $('message').textContent = String(error.message || error);
    $('message').className = 'error';
  }

  say(text) {
    $('message').textContent = text;
    $('message').className = '';
  }

  async connect() {
    await this.rpc.connect();
    this.connections++;
    this.setStatus('connected');
    this.info = await this.rpc.call('server.info');
    this.authenticated = false;  // authentication holds for one connection
    $('auth').hidden = !this.info.auth_required;
  }

  // The state now, then the streams, then the queue: a late joiner starts from a full snapshot.
  async follow() {
    this.onState(await this.rpc.call('cell.state'));
    await this.rpc.call('subscribe', { events: ['job', 'state'], state_rate_hz: STATE_RATE_HZ });
    await this.refreshJobs();
    this.traceDone = false;  // fetch what the trace gained while disconnected
  }

  onClose(detail) {
    this.setStatus(`disconnected (${detail.code}); reconnecting ...`);
    if (this.ready) setTimeout(() => this.reconnect(), RECONNECT_MS);
  }

  // The same server back on the same address (restarted, say): the cell is built already, the
  // streams start again.
  async reconnect() {
    try {
      await this.connect();
      await this.follow();
    } catch {
      if (!this.rpc.connected) return;  // onClose schedules the next try
      this.setStatus('reconnected, but the server did not answer; reload the page');
    }
  }

  onState(state) {
    this.view.applyState(state, performance.now());
    this.lastState = state;
    this.lastStateConnection = this.connections;  // which connection it came on
    this.stateCount++;
    $('time').textContent = `t = ${state.time_s.toFixed(2)} s, cycle ${state.cycle}`;
    if (state.mirror) this.showMirror(state.mirror);
    if (state.active_job !== this.activeJob) this.onActiveJob(state.active_job);
  }

  showMirror(mirror) {
    const parts = Object.entries(mirror.arms || {}).map(([arm, d]) =>
      `${arm}: TCP ${(d.tcp_divergence_m * 1000).toFixed(1)} mm, force ${d.force_divergence_n.toFixed(1)} N`);
    $('mirror').hidden = false;
    $('mirror').textContent = `real vs twin: ${parts.join('; ')} (limits ${(mirror.max_tcp_divergence_m * 1000).toFixed(0)} mm, ${mirror.max_force_divergence_n} N)`;
  }

  async onActiveJob(id) {
    this.activeJob = id;
    $('cancel').disabled = !id;
    this.refreshJobs();
    if (!id) return;
    $('job').textContent = id;
    this.showTrace(id);
    try {
      const status = await this.rpc.call('job.status', { id });
      if (id !== this.activeJob) return;  // another job started meanwhile: this answer is stale
      $('job').textContent = `${id} (${status.kind}): ${status.state}`;
      if (status.phase) this.setPhase(status.phase);
      if (id === this.traceJob) this.goal = status.request && status.request.effective_goal;
    } catch (e) {
      this.report(e);
    }
  }

  onJobEvent(event) {
    if (event.event === 'phase') {
      if (event.job === this.activeJob || !this.activeJob) this.setPhase(event.phase);
    } else if (event.event === 'state') {
      if (event.job === this.activeJob || event.state !== 'running') this.refreshJobs();
      if (event.job === this.traceJob && event.state !== 'queued' && event.state !== 'running') this.traceDone = false;
      if (event.job === this.activeJob && event.message) this.say(`${event.job}: ${event.state}: ${event.message}`);
    }
  }

  setPhase(phase) {
    if ($('phase').textContent !== phase) this.phaseChanges++;
    $('phase').textContent = phase;
  }

  // The plots show `id`'s trace: live while it runs, then whole.
  showTrace(id) {
    if (this.traceJob === id) return;
    this.traceJob = id;
    this.traceGeneration = (this.traceGeneration || 0) + 1;  // answers for an earlier choice are dropped
    this.traceOffset = 0;  // samples fetched from the server (the plots may keep fewer)
    this.traceDone = false;
    this.goal = null;
    this.view.setTarget(null);
    this.plots.reset(id);
    $('trace-job').textContent = id;
  }

  async pollTrace() {
    if (!this.traceJob || this.polling || !this.rpc.connected) return;
    if (this.traceDone && this.traceJob !== this.activeJob) return;
    this.polling = true;
    const generation = this.traceGeneration;
    try {
      for (;;) {
        const page = await this.rpc.call('job.trace', { id: this.traceJob, offset: this.traceOffset, limit: TRACE_PAGE });
        if (generation !== this.traceGeneration) break;
        this.traceOffset += page.samples.length;
        this.plots.append(page.samples);
        this.showGoal();
        const finished = page.state !== 'queued' && page.state !== 'running';
        if (page.samples.length < TRACE_PAGE || this.plots.full) {
          if (finished || this.plots.full) this.traceDone = true;
          break;
        }
      }
    } catch (e) {
      if (generation === this.traceGeneration) {
        if (e.kind !== 'not_found') this.report(e);
        this.traceDone = true;
      }
    } finally {
      this.polling = false;
    }
  }

  // An insertion's target: its start moved along the goal's direction by approach and depth.
  showGoal() {
    const first = this.plots.samples[0];
    if (!this.goal || !first || this.view.target.visible) return;
    const travel = this.goal.approach_distance_m + this.goal.insertion_depth_m;
    const p = first.p.map((x, i) => x + this.goal.direction[i] * travel);
    this.view.setTarget({ p, q: first.q });
  }

  async refreshJobs() {
    if (this.refreshing) {
      this.refreshAgain = true;
      return;
    }
    this.refreshing = true;
    try {
      do {
        this.refreshAgain = false;
        const list = await this.rpc.call('job.list', { limit: 12 });
        this.renderJobs(list);
      } while (this.refreshAgain);
    } catch (e) {
      this.report(e);
    } finally {
      this.refreshing = false;
    }
  }

  renderJobs(list) {
    $('queued').textContent = `${list.queued} queued`;
    const rows = list.jobs.slice().reverse().map((job) => {
      const li = document.createElement('li');
      li.dataset.job = job.id;
      li.className = job.state;
      const reason = job.result && job.result.reason && job.result.reason !== 'none' ? ` (${job.result.reason})` : '';
      li.textContent = `${job.id} ${job.kind} ${job.state}${reason}`;
      li.title = job.message || '';
      li.addEventListener('click', () => this.showTrace(job.id));
      return li;
    });
    $('jobs').replaceChildren(...rows);
    if (!this.activeJob) {
      const running = list.jobs.find((j) => j.state === 'running');
      $('job').textContent = running ? running.id : 'none';
    }
  }

  // Mutating calls authenticate first when the server asks for a token.
  async mutate(method, params) {
    if (this.info.auth_required && !this.authenticated) {
      await this.rpc.call('auth', { token: $('token').value });
      this.authenticated = true;
    }
    return this.rpc.call(method, params);
  }

  bindButtons() {
    const run = (button, action) => {
      $(button).addEventListener('click', async () => {
        $(button).disabled = true;
        try {
          await action();
        } catch (e) {
          this.report(e);
        } finally {
          $(button).disabled = button === 'cancel' && !this.activeJob;
        }
      });
    };
    const seed = () => Math.max(0, Math.floor(Number($('seed').value) || 0));
    run('demo', async () => {
      const r = await this.mutate('scene.reset', { scenario: 'table', assembly: $('assembly').value, seed: seed() });
      this.say(`scene: ${r.parts.join(', ')} on the table (seed ${r.seed})`);
    });
    run('assemble', async () => {
      this.say('planning ...');
      const r = await this.mutate('assemble', {
        assembly: $('assembly').value, strategy: $('strategy').value, options: { seed: seed() }, include_steps: false,
      });
      this.say(`${r.id}: planned (${r.plan_id}), ${r.state}`);
      this.showTrace(r.id);
    });
    run('cancel', async () => {
      if (!this.activeJob) return;
      const r = await this.mutate('job.cancel', { id: this.activeJob });
      this.say(`${r.id}: ${r.state}${r.message ? ': ' + r.message : ''}`);
    });
    $('png').addEventListener('click', () => this.download(this.plots.png(), `${this.traceJob || 'trace'}.png`));
    $('csv').addEventListener('click', () => {
      const url = URL.createObjectURL(new Blob([this.plots.csv()], { type: 'text/csv' }));
      this.download(url, `${this.traceJob || 'trace'}.csv`);
      setTimeout(() => URL.revokeObjectURL(url), 10000);
    });
  }

  download(url, name) {
    const a = document.createElement('a');
    a.href = url;
    a.download = name;
    a.click();
  }

  updateStats() {
    $('fps').textContent = `${this.view.fps()} fps, ${STATE_RATE_HZ} Hz stream`;
  }
}

const viewer = new Viewer();
window.twinsertViewer = viewer;
viewer.start().catch((e) => {
  viewer.report(e);
  viewer.setStatus('failed to start');
});
