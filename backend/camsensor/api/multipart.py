"""A streaming multipart/form-data reader for uploads.

Starlette's form parser spools every file completely before the route runs; this one
writes each part of the `files` field straight into a store TempFile (hashing and
counting as it goes, keeping at most the size limit on disk) and hands each finished
part to `on_file` right away, so memory stays at one chunk and a huge file costs no
more disk than the limit. A file over its limit ends the request there (FileTooLarge, a 413):
HTTP/1.1 has no way to skip to the next part without receiving the bytes in between, and
reading 700 MB to reject them is what a slow-loris upload wants.
"""

from __future__ import annotations

from collections.abc import Callable

from python_multipart.exceptions import FormParserError
from python_multipart.multipart import MultipartParser, parse_options_header
from starlette.concurrency import run_in_threadpool
from starlette.requests import ClientDisconnect, Request

from ..core.image_probe import SNIFF_BYTES
from ..store.errors import InvalidInput
from ..store.files import TempFile

FIELD = "files"
MAX_PART_HEADER_BYTES = 16 * 1024      # one part's headers (python-multipart hands them over unbounded)


class FileTooLarge(Exception):
    def __init__(self, name: str, temp: TempFile):
        super().__init__(name)
        self.name, self.head, self.limit_bytes = name, temp.head, temp.limit_bytes


class _Reader:
    def __init__(self, new_temp: Callable[[], TempFile], limit_for_head: Callable[[bytes], int],
                 on_file: Callable[[TempFile | None, str], list[dict]], max_files: int):
        self.new_temp, self.limit_for_head, self.on_file, self.max_files = new_temp, limit_for_head, on_file, max_files
        self.results: list[dict] = []
        self.n_files = 0
        self._header_name = b""
        self._header_value = b""
        self._disposition = b""
        self._temp: TempFile | None = None
        self._in_file_part = False
        self._filename = ""
        self._pending: list[tuple[str, object]] = []   # ("data", (temp, bytes)) / ("end", (temp, name))
        self._open: list[TempFile] = []
        self._names: dict[int, str] = {}             # id(temp) -> uploaded name, for FileTooLarge
        self._header_bytes = 0

    # parser callbacks (synchronous, no I/O: they only queue work) ---------------------
    def on_part_begin(self):
        self._disposition, self._temp, self._in_file_part = b"", None, False
        self._header_bytes = 0

    def _count_header(self, n: int) -> None:
        self._header_bytes += n
        if self._header_bytes > MAX_PART_HEADER_BYTES:
            raise InvalidInput(f"a part of the upload has more than {MAX_PART_HEADER_BYTES // 1024} KB of headers; "
                               "send plain multipart/form-data (one file name per part)")

    def on_header_field(self, data, start, end):
        self._count_header(end - start)
        self._header_name += data[start:end]

    def on_header_value(self, data, start, end):
        self._count_header(end - start)
        self._header_value += data[start:end]

    def on_header_end(self):
        if self._header_name.lower() == b"content-disposition":
            self._disposition = self._header_value
        self._header_name = self._header_value = b""

    def on_headers_finished(self):
        _kind, options = parse_options_header(self._disposition)
        if options.get(b"name") != FIELD.encode() or b"filename" not in options:
            return   # other fields are ignored
        self._in_file_part = True
        self._filename = options[b"filename"].decode("utf-8", "replace")
        self.n_files += 1
        if self.n_files <= self.max_files:
            self._temp = self.new_temp()
            self._open.append(self._temp)
            self._names[id(self._temp)] = self._filename

    def on_part_data(self, data, start, end):
        if self._temp is not None:
            self._pending.append(("data", (self._temp, bytes(data[start:end]))))

    def on_part_end(self):
        if self._in_file_part:
            self._pending.append(("end", (self._temp, self._filename)))
        self._temp, self._in_file_part = None, False

    # blocking work, run in a thread between chunks ------------------------------------
    def flush(self) -> None:
        pending, self._pending = self._pending, []
        for kind, (temp, payload) in pending:
            if kind == "data":
                if temp.limit_bytes is None:
                    head = (temp.head + payload)[:SNIFF_BYTES]
                    if len(head) >= 8:
                        temp.limit_bytes = self.limit_for_head(head)
                temp.write(payload)
                if temp.over_limit:   # stop here: the rest of this file is never read
                    raise FileTooLarge(self._names[id(temp)], temp)
            else:
                if temp is not None:
                    if temp.limit_bytes is None:
                        temp.limit_bytes = self.limit_for_head(temp.head)
                    self._open.remove(temp)
                self.results.extend(self.on_file(temp, payload))

    def discard_open(self) -> None:
        for temp in self._open:
            temp.discard()


async def receive_files(request: Request, *, new_temp, limit_for_head, on_file, max_files: int) -> list[dict]:
    """Stream the request's `files` parts through `on_file(temp or None, uploaded name) -> results`.
    `temp` is None for a file beyond `max_files`."""
    content_type, params = parse_options_header(request.headers.get("content-type", ""))
    if content_type != b"multipart/form-data" or b"boundary" not in params:
        raise InvalidInput("send the images as multipart/form-data in the field 'files' (many files or one zip)")
    reader = _Reader(new_temp, limit_for_head, on_file, max_files)
    parser = MultipartParser(params[b"boundary"], {
        "on_part_begin": reader.on_part_begin, "on_part_data": reader.on_part_data,
        "on_part_end": reader.on_part_end, "on_header_field": reader.on_header_field,
        "on_header_value": reader.on_header_value, "on_header_end": reader.on_header_end,
        "on_headers_finished": reader.on_headers_finished})
    try:
        async for chunk in request.stream():
            parser.write(chunk)
            await run_in_threadpool(reader.flush)
        parser.finalize()
        await run_in_threadpool(reader.flush)
    except FormParserError as exc:
        raise InvalidInput(f"the upload is not valid multipart/form-data ({exc})") from None
    except ClientDisconnect:
        raise InvalidInput("the upload was interrupted before it finished") from None
    finally:
        reader.discard_open()
    if reader.n_files == 0:
        raise InvalidInput("no files in the upload: send the images in the multipart field 'files'")
    return reader.results
