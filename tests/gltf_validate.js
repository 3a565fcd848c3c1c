// Validate a glTF 2.0 file with the Khronos validator; print its JSON report on stdout.
// Usage: node tests/gltf_validate.js MODULE_DIR FILE  (MODULE_DIR holds node_modules/)
const path = require("path");
const fs = require("fs");
const validator = require(path.join(path.resolve(process.argv[2]), "node_modules", "gltf-validator"));
const file = process.argv[3];
const data = new Uint8Array(fs.readFileSync(file));
validator
  .validateBytes(data, { uri: path.basename(file), maxIssues: 100 })
  .then((report) => {
    process.stdout.write(JSON.stringify(report));
  })
  .catch((error) => {
    process.stderr.write(String(error) + "\n");
    process.exit(1);
  });
