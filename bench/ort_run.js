#!/usr/bin/env node
// ONNX Runtime (onnxruntime-node, CPU) on an ONNX model, for the benchmark:
//   node bench/ort_run.js MODEL.onnx --input NAME=FILE.npy ... [--output-dir DIR]
//        [--repeat N] [--warmup W] [--threads K]
// All graph optimisations on, intra-op threads = K, inter-op 1, sequential.
// Prints `median_ms: X`, `min_ms: Y` and `peak_rss_mb: Z`; writes each output
// as DIR/<name>.npy (float32 / int64 only).
'use strict';
const fs = require('fs');
const path = require('path');
const ort = require('onnxruntime-node');

function readNpy(file) {
  const buf = fs.readFileSync(file);
  if (buf.readUInt32BE(0) !== 0x934e554d || buf.toString('latin1', 1, 6) !== 'NUMPY')
    throw new Error(`${file}: not a .npy file`);
  const major = buf[6];
  const hlen = major === 1 ? buf.readUInt16LE(8) : buf.readUInt32LE(8);
  const start = major === 1 ? 10 : 12;
  const header = buf.toString('latin1', start, start + hlen);
  const descr = /'descr':\s*'([^']+)'/.exec(header)[1];
  if (/'fortran_order':\s*True/.test(header)) throw new Error(`${file}: fortran order is not supported`);
  const shape = /'shape':\s*\(([^)]*)\)/.exec(header)[1].split(',').map((s) => s.trim()).filter((s) => s).map(Number);
  const data = buf.subarray(start + hlen);
  const copy = (Ctor) => new Ctor(data.buffer.slice(data.byteOffset, data.byteOffset + data.length));
  if (descr === '<f4') return new ort.Tensor('float32', copy(Float32Array), shape);
  if (descr === '<i8') return new ort.Tensor('int64', copy(BigInt64Array), shape);
  throw new Error(`${file}: dtype ${descr} is not supported`);
}

function writeNpy(file, tensor) {
  const descr = tensor.type === 'float32' ? '<f4' : tensor.type === 'int64' ? '<i8' : null;
  if (!descr) throw new Error(`output type ${tensor.type} is not supported`);
  const shape = tensor.dims.length === 1 ? `(${tensor.dims[0]},)` : `(${tensor.dims.join(', ')})`;
  let header = `{'descr': '${descr}', 'fortran_order': False, 'shape': ${shape}, }`;
  header += ' '.repeat(63 - ((10 + header.length) % 64)) + '\n';
  const head = Buffer.alloc(10);
  head.write('\x93NUMPY', 0, 'latin1');
  head[6] = 1;
  head[7] = 0;
  head.writeUInt16LE(header.length, 8);
  const d = tensor.data;
  fs.writeFileSync(file, Buffer.concat([head, Buffer.from(header, 'latin1'), Buffer.from(d.buffer, d.byteOffset, d.byteLength)]));
}

async function main() {
  const args = process.argv.slice(2);
  if (!args.length) throw new Error('usage: ort_run.js MODEL.onnx --input NAME=FILE.npy ... [--repeat N] [--threads K]');
  const model = args[0];
  const feeds = {};
  let outDir = null, repeat = 10, warmup = 2, threads = require('os').cpus().length;
  for (let i = 1; i < args.length; i++) {
    const a = args[i], v = args[++i];
    if (v === undefined) throw new Error(`${a} needs a value`);
    if (a === '--input') {
      const eq = v.indexOf('=');
      if (eq <= 0) throw new Error(`--input ${v}: expected NAME=FILE.npy`);
      feeds[v.slice(0, eq)] = readNpy(v.slice(eq + 1));
    } else if (a === '--output-dir') outDir = v;
    else if (a === '--repeat') repeat = Number(v);
    else if (a === '--warmup') warmup = Number(v);
    else if (a === '--threads') threads = Number(v);
    else throw new Error(`unknown option ${a}`);
  }
  const session = await ort.InferenceSession.create(model, {
    graphOptimizationLevel: 'all', intraOpNumThreads: threads, interOpNumThreads: 1, executionMode: 'sequential',
  });
  let outputs;
  for (let i = 0; i < warmup; i++) outputs = await session.run(feeds);
  const times = [];
  for (let i = 0; i < repeat; i++) {
    const t0 = process.hrtime.bigint();
    outputs = await session.run(feeds);
    times.push(Number(process.hrtime.bigint() - t0) / 1e6);
  }
  times.sort((a, b) => a - b);
  const median = times.length % 2 ? times[(times.length - 1) / 2] : (times[times.length / 2 - 1] + times[times.length / 2]) / 2;
  if (outDir) {
    fs.mkdirSync(outDir, { recursive: true });
    for (const [name, t] of Object.entries(outputs)) writeNpy(path.join(outDir, `${name}.npy`), t);
  }
  console.log(`ort_version: ${require('onnxruntime-node/package.json').version}`);
  console.log(`threads: ${threads}`);
  console.log(`median_ms: ${median.toFixed(3)}`);
  console.log(`min_ms: ${times[0].toFixed(3)}`);
  console.log(`peak_rss_mb: ${(process.resourceUsage().maxRSS / 1024).toFixed(1)}`);
}

main().catch((e) => { console.error(`ort_run: error: ${e.message}`); process.exit(1); });
