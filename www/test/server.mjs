// A tiny static file server for the browser tests (127.0.0.1, any free
// port): the built site at /, and extra folders under their own prefixes
// (the sample cases, generated frames).
import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';

const TYPES = {
  '.html': 'text/html; charset=utf-8', '.js': 'text/javascript', '.mjs': 'text/javascript',
  '.css': 'text/css', '.json': 'application/json', '.wasm': 'application/wasm',
  '.mp4': 'video/mp4', '.webm': 'video/webm', '.png': 'image/png', '.txt': 'text/plain',
};

/** Serves `root` at / and each `mounts[prefix]` folder at /prefix/. */
export function serve(root, mounts = {}) {
  const server = http.createServer((req, res) => {
    const url = new URL(req.url, 'http://x');
    let file = null;
    let rel = decodeURIComponent(url.pathname);
    for (const [prefix, dir] of Object.entries(mounts)) {
      if (rel.startsWith(`/${prefix}/`)) {
        file = path.join(dir, rel.slice(prefix.length + 2));
        if (!file.startsWith(path.resolve(dir))) file = null;
        break;
      }
    }
    if (!file) {
      if (rel.endsWith('/')) rel += 'index.html';
      file = path.join(root, rel);
      if (!file.startsWith(path.resolve(root))) file = null;
    }
    fs.stat(file ?? '', (err, st) => {
      if (err || !st.isFile()) {
        res.writeHead(404, { 'content-type': 'text/plain' });
        res.end('not found');
        return;
      }
      const type = TYPES[path.extname(file)] ?? 'application/octet-stream';
      // Byte ranges, as static hosts serve them: a <video> seeks only in a
      // resource served with ranges.
      const range = /^bytes=(\d*)-(\d*)$/.exec(req.headers.range ?? '');
      if (range && (range[1] || range[2])) {
        const start = range[1] ? Number(range[1]) : Math.max(0, st.size - Number(range[2]));
        const end = range[1] && range[2] ? Math.min(Number(range[2]), st.size - 1) : st.size - 1;
        if (start > end || start >= st.size) {
          res.writeHead(416, { 'content-range': `bytes */${st.size}` });
          res.end();
          return;
        }
        res.writeHead(206, {
          'content-type': type, 'content-length': end - start + 1, 'cache-control': 'no-store',
          'accept-ranges': 'bytes', 'content-range': `bytes ${start}-${end}/${st.size}`,
        });
        fs.createReadStream(file, { start, end }).pipe(res);
        return;
      }
      res.writeHead(200, {
        'content-type': type,
        'content-length': st.size,
        'cache-control': 'no-store',
        'accept-ranges': 'bytes',
      });
      fs.createReadStream(file).pipe(res);
    });
  });
  return new Promise((resolve) => {
    server.listen(0, '127.0.0.1', () => {
      const { port } = server.address();
      resolve({ url: `http://127.0.0.1:${port}`, close: () => new Promise((r) => server.close(r)) });
    });
  });
}
