// What the browser test and the viewer benchmark share: a twinsert-server on free loopback ports
// (its JSON-lines port and its viewer port), a JSON-lines client for the checks from outside the
// page, and Debian's Chromium driven by playwright-core (no browser download).
import { spawn } from 'node:child_process';
import net from 'node:net';
import readline from 'node:readline';
import { chromium } from 'playwright-core';

export const CHROMIUM = process.env.TWINSERT_CHROMIUM || '/usr/bin/chromium';

// Starts the server; resolves with {process, port, url} once it printed both addresses. The
// viewer's port is a free one unless `httpPort` names it.
export function startServer(extraArgs = [], httpPort = 0) {
  const binary = process.env.TWINSERT_SERVER;
  if (!binary) throw new Error('TWINSERT_SERVER must name the twinsert-server binary');
  const child = spawn(binary, ['--listen', '127.0.0.1:0', '--http', `127.0.0.1:${httpPort}`, '--backend', 'twin',
    '--log-level', 'warn', ...extraArgs], { stdio: ['ignore', 'pipe', 'inherit'] });
  return new Promise((resolve, reject) => {
    let port = null;
    const lines = readline.createInterface({ input: child.stdout });
    lines.on('line', (line) => {
      const listening = line.match(/^listening \S+ (\d+)$/);
      if (listening) port = Number(listening[1]);
      const viewer = line.match(/^viewer (http:\/\/\S+)$/);
      if (viewer && port) resolve({ process: child, port, url: viewer[1] });
    });
    child.on('exit', (code) => reject(new Error(`twinsert-server exited (${code}) before listening`)));
    child.on('error', reject);
  });
}

export function stopServer(server) {
  return new Promise((resolve) => {
    if (server.process.exitCode !== null) return resolve(server.process.exitCode);
    server.process.on('exit', (code) => resolve(code));
    server.process.kill('SIGTERM');
  });
}

// JSON-RPC over JSON lines (docs/protocol.md), the way a factory client talks to the server.
export class LineClient {
  static connect(port) {
    return new Promise((resolve, reject) => {
      const socket = net.createConnection({ host: '127.0.0.1', port }, () => resolve(new LineClient(socket)));
      socket.on('error', reject);
    });
  }

  constructor(socket) {
    this.socket = socket;
    this.nextId = 1;
    this.pending = new Map();
    readline.createInterface({ input: socket }).on('line', (line) => {
      const message = JSON.parse(line);
      const waiting = this.pending.get(message.id);
      if (!waiting) return;
      this.pending.delete(message.id);
      if (message.error) waiting.reject(new Error(`${message.error.data?.kind}: ${message.error.message}`));
      else waiting.resolve(message.result);
    });
  }

  call(method, params) {
    const id = this.nextId++;
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject });
      this.socket.write(JSON.stringify({ jsonrpc: '2.0', id, method, params }) + '\n');
    });
  }

  close() {
    this.socket.end();
  }
}

export async function launchBrowser() {
  return chromium.launch({
    executablePath: CHROMIUM,
    args: ['--no-sandbox', '--enable-unsafe-swiftshader', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--no-first-run', '--disable-quic'],
  });
}

// Polls `probe` (a function evaluated in the page) until it returns a truthy value.
export async function waitInPage(page, probe, arg, timeoutMs, what) {
  const handle = await page.waitForFunction(probe, arg, { timeout: timeoutMs, polling: 20 }).catch((e) => {
    throw new Error(`${what}: ${e.message.split('\n')[0]}`);
  });
  return handle.jsonValue();
}
