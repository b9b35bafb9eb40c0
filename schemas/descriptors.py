"""Self-contained protobuf schemas: a message type's FileDescriptorSet, as MCAP files (the
recorder) and Foxglove's WebSocket protocol (the Foxglove bridge) embed it for their readers."""

from __future__ import annotations

from google.protobuf.descriptor import FileDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorSet


def build_file_descriptor_set(file: FileDescriptor) -> FileDescriptorSet:
    """The FileDescriptorSet of `file` and its transitive dependencies, dependencies first.

    Each file appears once, so readers that add the set to a fresh pool (mcap-protobuf-support,
    Foxglove, Rerun) never see a duplicate definition.
    """
    fds = FileDescriptorSet()
    seen: set[str] = set()

    def visit(fd: FileDescriptor) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            visit(dep)
        fd.CopyToProto(fds.file.add())

    visit(file)
    return fds
