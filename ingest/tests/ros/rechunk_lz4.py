"""Rewrites an MCAP file with lz4-compressed chunks, using the Python `mcap` package.

Usage: python rechunk_lz4.py IN.mcap OUT.mcap

Copies the profile, metadata (first, as recorders write it), attachments, schemas, channels and
messages in log-time order; only the chunk compression changes.
"""
import sys

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer


def main(src, dst):
    with open(src, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        metadata = list(reader.iter_metadata())
        attachments = list(reader.iter_attachments())
        messages = list(reader.iter_messages(log_time_order=True))
    with open(dst, "wb") as out:
        w = Writer(out, compression=CompressionType.LZ4, chunk_size=32 * 1024)
        w.start(profile=header.profile, library=header.library)
        for m in metadata:
            w.add_metadata(m.name, m.metadata)
        for a in attachments:
            w.add_attachment(a.log_time, a.create_time, a.name, a.media_type, a.data)
        schemas, channels = {}, {}
        for schema, channel, message in messages:
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0), channel.metadata
                )
            w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence)
        w.finish()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
