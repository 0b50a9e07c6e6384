// Runs solver-wasm/examples/stage_times.rs compiled to wasm32 in Node: the
// program's clock and console are the two imports given here. The solver's
// wasm-bindgen imports stay in the module unprocessed (the timed code calls
// none of them), so each is a function that throws if it ever is called.
// Usage: node scripts/stage-times.mjs FILE.wasm
import fs from 'node:fs';

const file = process.argv[2];
if (!file) throw new Error('usage: node scripts/stage-times.mjs FILE.wasm');
const module = new WebAssembly.Module(fs.readFileSync(file));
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
    print: (ptr, len) => console.log(new TextDecoder().decode(new Uint8Array(memory.buffer, ptr, len))),
  },
});
memory = instance.exports.memory;
instance.exports.run();
