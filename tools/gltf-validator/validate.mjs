// Khronos glTF-Validator over files: `node validate.mjs FILE...` prints one JSON array on
// stdout, one validation report per file (in order). External resources (buffers, images)
// are read from the file's own folder only. Exit 0 when every file was read and
// validated (whatever the reports say), 2 on a usage error or an unreadable file.
import { readFile } from "node:fs/promises";
import path from "node:path";
import * as validator from "gltf-validator";

const files = process.argv.slice(2);
if (files.length === 0) {
  console.error("usage: node validate.mjs FILE.gltf|FILE.glb...");
  process.exit(2);
}

async function validate(file) {
  const folder = path.resolve(path.dirname(file));
  const data = await readFile(file);
  return validator.validateBytes(new Uint8Array(data), {
    uri: path.basename(file),
    maxIssues: 0,
    writeTimestamp: false,
    externalResourceFunction: async (uri) => {
      const target = path.resolve(folder, decodeURIComponent(uri));
      if (!target.startsWith(folder + path.sep)) {
        throw new Error(`${uri}: outside the asset's folder`);
      }
      return new Uint8Array(await readFile(target));
    },
  });
}

try {
  const reports = [];
  for (const f of files) {
    reports.push(await validate(f));
  }
  process.stdout.write(JSON.stringify(reports) + "\n");
} catch (e) {
  console.error(`glTF-Validator: ${e}`);
  process.exit(2);
}
