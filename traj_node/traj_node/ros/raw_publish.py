"""
Publish an already serialized message without holding the interpreter lock.

rclpy's ``Publisher.publish(bytes)`` holds the GIL while the middleware takes the message: for
the JointTrajectory of a long plan (tens of megabytes) that is 8-50 ms measured here, during
which the streaming thread cannot run. :func:`publish_serialized` makes the same call into
rcl (``rcl_publish_serialized_message``, on the publisher's own ``rcl_publisher_t``) through
ctypes, which releases the GIL for the duration of a foreign call. The publisher's handle is
held meanwhile, as rclpy holds it, so it cannot be destroyed under the call.

Where that is not possible (no rcl library found in the process, or a publisher class with a
``publish`` of its own, such as a lifecycle publisher that drops messages while inactive) it
publishes through ``publisher.publish``.
"""

import ctypes
import threading

RCL_RET_OK = 0


class _Allocator(ctypes.Structure):
    """rcutils_allocator_t."""

    _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                ('state', ctypes.c_void_p)]


class _SerializedMessage(ctypes.Structure):
    """rcl_serialized_message_t (rcutils_uint8_array_t)."""

    _fields_ = [('buffer', ctypes.c_void_p), ('buffer_length', ctypes.c_size_t),
                ('buffer_capacity', ctypes.c_size_t), ('allocator', _Allocator)]


_lock = threading.Lock()
_libraries = []  # [what _rcl returns] once looked up: its tuple, or None (not found)


def _loaded_library(name):
    """Return the already loaded shared library ``name`` (e.g. 'librcl.so'), or None."""
    try:
        with open('/proc/self/maps') as maps:
            paths = {line.split()[-1] for line in maps if line.rstrip().endswith('/' + name)}
    except OSError:
        paths = set()
    for path in sorted(paths) or [name]:
        try:
            return ctypes.CDLL(path)
        except OSError:
            continue
    return None


def _rcl():
    """Return ``(librcl, the default allocator, rcutils_reset_error)``, or None (not found)."""
    with _lock:
        if not _libraries:
            rcl, rcutils = _loaded_library('librcl.so'), _loaded_library('librcutils.so')
            found = None
            if rcl is not None and rcutils is not None:
                try:
                    publish = rcl.rcl_publish_serialized_message
                    default_allocator = rcutils.rcutils_get_default_allocator
                except AttributeError:
                    publish = None
                if publish is not None:
                    publish.restype = ctypes.c_int32
                    publish.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage),
                                        ctypes.c_void_p]
                    default_allocator.restype = _Allocator
                    default_allocator.argtypes = []
                    found = (rcl, default_allocator(), rcutils.rcutils_reset_error)
            _libraries.append(found)
        return _libraries[0]


def publish_serialized(publisher, data):
    """
    Publish the serialized message ``data`` (bytes, CDR as serialize_message gives it).

    With the GIL released during the middleware's call when the publisher is a plain rclpy
    Publisher and rcl is found (see the module docstring), else through
    ``publisher.publish``. Raises RuntimeError when rcl refuses the message.
    """
    from rclpy.publisher import Publisher

    found = _rcl() if type(publisher) is Publisher else None
    if found is None or type(data) is not bytes:
        publisher.publish(data)
        return
    rcl, allocator, reset_error = found
    # c_char_p over a bytes object points at its own buffer (no copy); ``data`` outlives the call.
    message = _SerializedMessage(ctypes.cast(ctypes.c_char_p(data), ctypes.c_void_p),
                                 len(data), len(data), allocator)
    with publisher.handle:
        result = rcl.rcl_publish_serialized_message(publisher.handle.pointer,
                                                    ctypes.byref(message), None)
    if result != RCL_RET_OK:
        reset_error()  # rcl set its error state: clear it, as rclpy does after raising
        raise RuntimeError(f'rcl_publish_serialized_message returned {result} for a '
                           f'{len(data)}-byte message on {publisher.topic_name}')
