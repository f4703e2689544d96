// Validate one .gltf/.glb file with the Khronos glTF validator and print the
// report as JSON on stdout. Usage: node validate.mjs FILE
// Exit status: 0 when the report was produced (check its counts), 2 on usage
// or load failure. External resources (.bin) are read next to FILE.
import fs from "node:fs";
import path from "node:path";
import { createRequire } from "node:module";

const require = createRequire(import.meta.url);
const validator = require("gltf-validator");

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate.mjs FILE.gltf|FILE.glb");
  process.exit(2);
}
const full = path.resolve(file);
let bytes;
try {
  bytes = new Uint8Array(fs.readFileSync(full));
} catch (e) {
  console.error(`${full}: ${e}`);
  process.exit(2);
}
try {
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(full),
    maxIssues: 1000,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        const p = path.resolve(path.dirname(full), decodeURIComponent(uri));
        fs.readFile(p, (err, data) => (err ? reject(err.toString()) : resolve(new Uint8Array(data))));
      }),
  });
  console.log(JSON.stringify(report, null, 2));
} catch (e) {
  console.error(`${full}: validator failed: ${e}`);
  process.exit(2);
}
