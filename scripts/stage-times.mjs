// Runs solver-wasm/examples/stage_times.rs compiled to wasm32 in Node, or
// with --chromium in headless Chromium (the page's engine, newer than
// Node's): the program's clock and console are the two imports given here.
// The solver's wasm-bindgen imports stay in the module unprocessed (the timed
// code calls none of them), so each is a function that throws if it ever is
// called.
// Usage: node scripts/stage-times.mjs [--chromium] FILE.wasm
import fs from 'node:fs';
import http from 'node:http';
import { createRequire } from 'node:module';

const args = process.argv.slice(2);
const inChromium = args.includes('--chromium');
const file = args.find((a) => !a.startsWith('--'));
if (!file) throw new Error('usage: node scripts/stage-times.mjs [--chromium] FILE.wasm');

/** Instantiates the program's bytes with its imports and runs it; `print`
 * gets each line it writes. The same source runs in Node and in the page. */
function runProgram(bytes, print) {
  const module = new WebAssembly.Module(bytes);
  const imports = {};
  for (const i of WebAssembly.Module.imports(module)) {
    if (i.kind !== 'function') throw new Error(`unexpected import ${i.module}.${i.name} (${i.kind})`);
    (imports[i.module] ??= {})[i.name] = () => {
      throw new Error(`${i.module}.${i.name} called`);
    };
  }
  let memory;
  const instance = new WebAssembly.Instance(module, {
    ...imports,
    host: {
      now_ms: () => performance.now(),
      print: (ptr, len) => print(new TextDecoder().decode(new Uint8Array(memory.buffer, ptr, len))),
    },
  });
  memory = instance.exports.memory;
  instance.exports.run();
}

if (!inChromium) {
  runProgram(fs.readFileSync(file), (line) => console.log(line));
} else {
  // Served cross-origin isolated, so that the page's clock has 5 µs steps
  // rather than 100 µs; the program runs on the page's main thread.
  const wasm = fs.readFileSync(file);
  const server = http.createServer((req, res) => {
    const headers = { 'Cross-Origin-Opener-Policy': 'same-origin', 'Cross-Origin-Embedder-Policy': 'require-corp' };
    if (req.url === '/program.wasm') {
      res.writeHead(200, { ...headers, 'Content-Type': 'application/wasm' });
      res.end(wasm);
    } else {
      res.writeHead(200, { ...headers, 'Content-Type': 'text/html' });
      res.end('<!doctype html><title>stage times</title>');
    }
  });
  await new Promise((r) => server.listen(0, '127.0.0.1', r));
  const { chromium } = createRequire(new URL('../www/package.json', import.meta.url))('playwright-core');
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking'],
  });
  try {
    const page = await browser.newPage();
    await page.goto(`http://127.0.0.1:${server.address().port}/`);
    const out = await page.evaluate(async (src) => {
      if (!crossOriginIsolated) throw new Error('the page is not cross-origin isolated: its clock would have 100 µs steps');
      const bytes = await (await fetch('/program.wasm')).arrayBuffer();
      const lines = [];
      // eslint-disable-next-line no-new-func
      new Function('bytes', 'print', `(${src})(bytes, print)`)(bytes, (l) => lines.push(l));
      return lines;
    }, runProgram.toString());
    console.log(`(Chromium ${browser.version()})`);
    for (const line of out) console.log(line);
  } finally {
    await browser.close();
    server.close();
  }
}
