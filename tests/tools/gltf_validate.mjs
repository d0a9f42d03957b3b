// Validate .glb/.gltf files with the Khronos glTF validator library.
// Usage: node gltf_validate.mjs VALIDATOR_DIR FILE...
// Prints one JSON line per file: {"file", "errors", "warnings", "infos", "hints",
// "messages": [{code, severity, pointer, message}]}; exit code 0 unless a file could
// not be validated at all.
import fs from "node:fs";
import path from "node:path";
import { createRequire } from "node:module";

const [validatorDir, ...files] = process.argv.slice(2);
const require = createRequire(import.meta.url);
const validator = require(path.resolve(validatorDir));

let failed = false;
for (const file of files) {
  const full = path.resolve(file);
  const bytes = new Uint8Array(fs.readFileSync(full));
  try {
    const result = await validator.validateBytes(bytes, {
      uri: path.basename(full),
      maxIssues: 0,
      externalResourceFunction: (uri) =>
        new Promise((resolve, reject) => {
          const target = path.resolve(path.dirname(full), decodeURIComponent(uri));
          fs.readFile(target, (err, data) => (err ? reject(err.toString()) : resolve(new Uint8Array(data))));
        }),
    });
    const issues = result.issues;
    console.log(JSON.stringify({
      file,
      errors: issues.numErrors,
      warnings: issues.numWarnings,
      infos: issues.numInfos,
      hints: issues.numHints,
      messages: issues.messages.map((m) => ({ code: m.code, severity: m.severity, pointer: m.pointer ?? null, message: m.message })),
    }));
  } catch (err) {
    failed = true;
    console.log(JSON.stringify({ file, fatal: String(err) }));
  }
}
process.exit(failed ? 1 : 0);
