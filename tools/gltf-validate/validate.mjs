// Validate a glTF 2.0 file (.glb or .gltf) with the Khronos validator; print the report as JSON.
// Usage: node validate.mjs FILE [--max-issues N]   Exit code: 0 valid, 1 errors, 2 could not run.
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

const file = process.argv[2];
if (!file) {
  console.error("usage: node validate.mjs FILE.glb|FILE.gltf");
  process.exit(2);
}
try {
  const bytes = new Uint8Array(await readFile(file));
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 1000,
    // .gltf files may reference .bin buffers or images beside them.
    externalResourceFunction: async (uri) =>
      new Uint8Array(await readFile(path.join(path.dirname(file), decodeURIComponent(uri)))),
  });
  console.log(JSON.stringify(report, null, 2));
  process.exit(report.issues.numErrors > 0 ? 1 : 0);
} catch (err) {
  console.error(`gltf-validate: ${file}: ${err && err.message ? err.message : err}`);
  process.exit(2);
}
