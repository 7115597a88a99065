"""Reads a propel playback.mcap with the `mcap` package and validates every message against the
Foxglove JSON schemas of the `@foxglove/schemas` npm package (read through node) or, for propel's
own channels, against the schema embedded in the file. Prints a JSON summary for the Rust test.

usage: check_playback.py PLAYBACK.mcap FOXGLOVE_JSONSCHEMA_INDEX_JS
Exit status 1 (with the reason on stderr) on any invalid message or schema mismatch.
"""
import json
import os
import subprocess
import sys

import jsonschema
from mcap.reader import make_reader


def official_schemas(index_js):
    code = (
        "const s = require(process.argv[1]);"
        "process.stdout.write(JSON.stringify({'foxglove.SceneUpdate': s.SceneUpdate,"
        " 'foxglove.FrameTransform': s.FrameTransform}));"
    )
    out = subprocess.run(["node", "-e", code, os.path.abspath(index_js)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def main():
    path, index_js = sys.argv[1], sys.argv[2]
    official = official_schemas(index_js)
    validators = {}
    summary = {"topics": {}, "schemas": {}, "first": {}, "errors": []}
    with open(path, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary["profile"] = header.profile
        summary["metadata"] = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        last_time = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            embedded = json.loads(schema.data)
            summary["schemas"][schema.name] = schema.encoding
            if schema.name in official:
                if embedded != official[schema.name]:
                    summary["errors"].append(f"{schema.name}: embedded schema differs from @foxglove/schemas")
                ref = official[schema.name]
            else:
                ref = embedded
            if schema.name not in validators:
                cls = jsonschema.validators.validator_for(ref)
                cls.check_schema(ref)
                validators[schema.name] = cls(ref)
            if channel.message_encoding != "json":
                summary["errors"].append(f"{channel.topic}: encoding {channel.message_encoding}")
            msg = json.loads(message.data)
            errs = list(validators[schema.name].iter_errors(msg))
            if errs:
                summary["errors"].append(f"{channel.topic} @ {message.log_time}: {errs[0].message}")
            t = summary["topics"].setdefault(channel.topic, {"schema": schema.name, "messages": 0})
            t["messages"] += 1
            if message.log_time < last_time.get(channel.topic, 0):
                summary["errors"].append(f"{channel.topic}: log time goes back at {message.log_time}")
            last_time[channel.topic] = message.log_time
            if channel.topic not in summary["first"]:
                summary["first"][channel.topic] = {"log_time_ns": message.log_time, "message": msg}
    print(json.dumps(summary))
    if summary["errors"]:
        print("\n".join(summary["errors"][:20]), file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
