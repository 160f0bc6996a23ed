// JSON-RPC 2.0 over the server's WebSocket (/rpc): the same messages as the TCP port, one per text
// frame (docs/protocol.md). Notifications are dispatched as events named after their method
// ("cell.state", "job.event"); "open" and "close" report the connection.

export class RpcError extends Error {
  constructor(error) {
    super(error.message);
    this.code = error.code;
    this.kind = error.data && error.data.kind;
    this.data = error.data;
  }
}

export class RpcClient extends EventTarget {
  constructor(url) {
    super();
    this.url = url;
    this.nextId = 1;
    this.pending = new Map();
    this.socket = null;
    this.messagesReceived = 0;
  }

  // Resolves when the socket is open; rejects when it cannot be opened.
  connect() {
    return new Promise((resolve, reject) => {
      const socket = new WebSocket(this.url);
      this.socket = socket;
      socket.onopen = () => {
        this.dispatchEvent(new Event('open'));
        resolve();
      };
      socket.onerror = () => reject(new Error(`cannot connect to ${this.url}`));
      socket.onclose = (e) => {
        for (const { reject: fail } of this.pending.values()) fail(new Error(`connection closed (${e.code})`));
        this.pending.clear();
        this.dispatchEvent(new CustomEvent('close', { detail: { code: e.code, reason: e.reason } }));
      };
      socket.onmessage = (m) => this.receive(m.data);
    });
  }

  get connected() {
    return this.socket !== null && this.socket.readyState === WebSocket.OPEN;
  }

  call(method, params) {
    if (!this.connected) return Promise.reject(new Error('not connected to the server'));
    const id = this.nextId++;
    const request = { jsonrpc: '2.0', id, method };
    if (params !== undefined) request.params = params;
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject });
      this.socket.send(JSON.stringify(request));
    });
  }

  receive(text) {
    this.messagesReceived++;
    let message;
    try {
      message = JSON.parse(text);
    } catch {
      return;  // the server sends JSON only; nothing to do with anything else
    }
    if (message.method) {
      this.dispatchEvent(new CustomEvent(message.method, { detail: message.params }));
      return;
    }
    const waiting = this.pending.get(message.id);
    if (!waiting) return;  // e.g. an error with id null: a line the server could not read
    this.pending.delete(message.id);
    if (message.error) waiting.reject(new RpcError(message.error));
    else waiting.resolve(message.result);
  }
}
