// Validates the Foxglove-typed messages of a recording against Foxglove's own JSON schemas
// (the @foxglove/schemas npm package).
//
//   node tools/foxglove/check.mjs MESSAGES.jsonl
//
// MESSAGES.jsonl: one {"topic", "schema", "message"} object per line (tools/foxglove/extract.py).
// Exit 0 if every message is valid, 1 otherwise.
import { readFileSync } from "node:fs";
import AjvModule from "ajv";
const Ajv = AjvModule.default ?? AjvModule;
import { createRequire } from "node:module";
const schemas = createRequire(import.meta.url)("@foxglove/schemas/jsonschema");

const ajv = new Ajv({ strict: false, allErrors: true });
const validators = {};
const counts = {};
let invalid = 0;
for (const line of readFileSync(process.argv[2], "utf8").split("\n")) {
  if (!line.trim()) continue;
  const { topic, schema, message } = JSON.parse(line);
  const name = schema.replace(/^foxglove\./, "");
  const published = schemas[name];
  if (!published) {
    console.log(`${topic}: no Foxglove schema named ${schema}`);
    invalid++;
    continue;
  }
  validators[name] ??= ajv.compile(published);
  counts[topic] = (counts[topic] ?? 0) + 1;
  if (!validators[name](message)) {
    invalid++;
    if (invalid <= 10) console.log(`${topic} message ${counts[topic]}: ${ajv.errorsText(validators[name].errors)}`);
  }
}
const total = Object.values(counts).reduce((a, b) => a + b, 0);
console.log(`Foxglove schemas (@foxglove/schemas): ${total} messages on ${Object.keys(counts).sort().join(", ")}: ${invalid === 0 ? "all valid" : `${invalid} invalid`}`);
process.exit(invalid === 0 && total > 0 ? 0 : 1);
