// Validates glTF/GLB files with the Khronos glTF validator (npm `gltf-validator`), for the
// export tests: `node e2e/gltf-validate.mjs FILE...` prints one JSON object per line,
// {"file", "errors", "warnings", "infos", "hints", "messages": [first issues]}, and exits
// 0 (the caller judges the counts) or 2 when a file cannot be read.
import fs from "node:fs";
import path from "node:path";
import validator from "gltf-validator";

for (const file of process.argv.slice(2)) {
  let bytes;
  try {
    bytes = new Uint8Array(fs.readFileSync(file));
  } catch (e) {
    console.error(`error: ${file}: ${e.message}`);
    process.exit(2);
  }
  const dir = path.dirname(file);
  const report = await validator.validateBytes(bytes, {
    uri: path.basename(file),
    maxIssues: 0,
    externalResourceFunction: (uri) =>
      new Promise((resolve, reject) => {
        fs.readFile(path.join(dir, decodeURIComponent(uri)), (err, data) => (err ? reject(err) : resolve(new Uint8Array(data))));
      }),
  });
  const n = report.issues;
  console.log(
    JSON.stringify({
      file,
      errors: n.numErrors,
      warnings: n.numWarnings,
      infos: n.numInfos,
      hints: n.numHints,
      messages: n.messages.slice(0, 20).map((m) => `${["error", "warning", "info", "hint"][m.severity]} ${m.code}: ${m.message} (${m.pointer ?? ""})`),
    }),
  );
}
