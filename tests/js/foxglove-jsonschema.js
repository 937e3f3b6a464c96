// Prints Foxglove's own JSON Schemas of its well-known messages (@foxglove/schemas), as one
// JSON object {"foxglove.SceneUpdate": schema, ...}, for the tests that check what this
// project writes against them.
const schemas = require("@foxglove/schemas/jsonschema");
const out = {};
for (const [name, schema] of Object.entries(schemas)) {
  out[`foxglove.${name}`] = schema;
}
process.stdout.write(JSON.stringify(out));
