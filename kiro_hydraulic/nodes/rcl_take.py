"""Take a raw message together with the GID of the DDS writer that sent it.

rclpy 7.1.6 does not give it: ``take_message(raw=True)`` returns a MessageInfo dict with
``source_timestamp``, ``received_timestamp``, ``publication_sequence_number`` and
``reception_sequence_number`` only (measured), although rcl fills ``rmw_message_info_t.publisher_gid``
on every take. So this module calls ``rcl_take_serialized_message`` itself through ctypes, on the
``rcl_subscription_t`` rclpy already owns (``Subscription.handle.pointer``), and adds
``publisher_gid`` (16 bytes) to the info. The same 16 bytes are the ``endpoint_gid`` that
``Node.get_publishers_info_by_topic`` lists for the writer, so a receiver can tell which node sent a
sample (the plant: docs/decisions/0011). Cost: ≈ 5 µs per take (measured, an empty take).

The structs are those of rcl/rmw in ROS 2 Jazzy (``RMW_GID_STORAGE_SIZE`` = 16).
"""

from __future__ import annotations

import ctypes
import os
import sys


class _Allocator(ctypes.Structure):
    _fields_ = [("allocate", ctypes.c_void_p), ("deallocate", ctypes.c_void_p), ("reallocate", ctypes.c_void_p),
                ("zero_allocate", ctypes.c_void_p), ("state", ctypes.c_void_p)]


class _Uint8Array(ctypes.Structure):  # rcutils_uint8_array_t = rmw_serialized_message_t
    _fields_ = [("buffer", ctypes.POINTER(ctypes.c_uint8)), ("buffer_length", ctypes.c_size_t),
                ("buffer_capacity", ctypes.c_size_t), ("allocator", _Allocator)]


class _Gid(ctypes.Structure):
    _fields_ = [("implementation_identifier", ctypes.c_char_p), ("data", ctypes.c_uint8 * 16)]


class _MessageInfo(ctypes.Structure):  # rmw_message_info_t
    _fields_ = [("source_timestamp", ctypes.c_int64), ("received_timestamp", ctypes.c_int64),
                ("publication_sequence_number", ctypes.c_uint64), ("reception_sequence_number", ctypes.c_uint64),
                ("publisher_gid", _Gid), ("from_intra_process", ctypes.c_bool)]


RCL_RET_OK = 0
RCL_RET_SUBSCRIPTION_TAKE_FAILED = 401


def _load(name: str):
    """The library rclpy has loaded already (same soname), else the one beside the interpreter's prefix."""
    try:
        return ctypes.CDLL(name)
    except OSError:
        return ctypes.CDLL(os.path.join(sys.prefix, "lib", name))


class GidTaker:
    """``take(sub)`` -> ``(bytes, info)`` with ``info["publisher_gid"]``, or None when nothing is queued."""

    def __init__(self, capacity: int = 4096):
        self._rcl = _load("librcl.so")
        rcutils = _load("librcutils.so")
        rcutils.rcutils_get_default_allocator.restype = _Allocator
        rcutils.rcutils_uint8_array_init.argtypes = [ctypes.POINTER(_Uint8Array), ctypes.c_size_t,
                                                     ctypes.POINTER(_Allocator)]
        self._rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Uint8Array),
                                                          ctypes.POINTER(_MessageInfo), ctypes.c_void_p]
        self._alloc = rcutils.rcutils_get_default_allocator()
        self._msg = _Uint8Array()
        if rcutils.rcutils_uint8_array_init(ctypes.byref(self._msg), capacity, ctypes.byref(self._alloc)):
            raise MemoryError("rcutils_uint8_array_init failed")
        self._info = _MessageInfo()

        self._take = self._rcl.rcl_take_serialized_message
        self._refs = (ctypes.byref(self._msg), ctypes.byref(self._info), None)  # made once: a take is per sample

    def take(self, sub):
        handle = sub.handle
        with handle:
            rc = self._take(handle.pointer, *self._refs)
        if rc == RCL_RET_SUBSCRIPTION_TAKE_FAILED:
            return None
        if rc != RCL_RET_OK:
            raise RuntimeError(f"rcl_take_serialized_message failed: {rc}")
        i = self._info
        buf = ctypes.string_at(self._msg.buffer, self._msg.buffer_length)
        return buf, {"source_timestamp": i.source_timestamp, "received_timestamp": i.received_timestamp,
                     "publication_sequence_number": i.publication_sequence_number,
                     "publisher_gid": bytes(i.publisher_gid.data)}
