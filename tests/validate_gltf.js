// Runs the Khronos glTF Validator on one file and prints its report.
// Usage: node tests/validate_gltf.js FILE.glb   (NODE_PATH must reach gltf-validator)
const fs = require('fs');
const validator = require('gltf-validator');
const path = process.argv[2];
const data = new Uint8Array(fs.readFileSync(path));
validator
  .validateBytes(data, { maxIssues: 100 })
  .then((report) => {
    console.log(JSON.stringify(report.issues, null, 1));
    process.exit(report.issues.numErrors > 0 ? 1 : 0);
  })
  .catch((e) => {
    console.error(e);
    process.exit(2);
  });
