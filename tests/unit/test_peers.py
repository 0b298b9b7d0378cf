"""The datagram reader of both ends (apf_gcs.peers): one parser per datagram and
sender, the vehicle's peer pinned, strangers dropped and counted."""

import socket

from pymavlink.dialects.v20 import ardupilotmega as m2

from apf_gcs.mavlink.peers import DatagramPeers, signing_key

VEHICLE, STRANGER = ("127.0.0.1", 14551), ("127.0.0.1", 40000)


class Conn:
    """What DatagramPeers reads of a pymavlink connection."""

    def __init__(self, listening=True) -> None:
        self.udp_server, self.clients = listening, set()
        self.mav = m2.MAVLink(None, 255, 190)
        self.port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.destination_addr = VEHICLE


def heartbeat(sysid=1, compid=1, custom_mode=4):
    enc = m2.MAVLink(None, sysid, compid)
    return enc.heartbeat_encode(2, 3, 1, custom_mode, 4).pack(enc)


def test_a_truncated_frame_costs_only_its_own_datagram():
    peers = DatagramPeers(Conn(), {1})
    assert len(peers.datagram(heartbeat(), VEHICLE)) == 1
    assert peers.datagram(heartbeat()[:7], VEHICLE) == []  # a frame cut short
    assert len(peers.datagram(heartbeat() + heartbeat(), VEHICLE)) == 2  # the next datagram is whole
    assert peers.stats["truncated_frames"] == 1 and peers.stats["frames"] == 3


def test_the_first_peer_of_the_vehicles_sysid_is_pinned_and_strangers_are_dropped():
    conn = Conn()
    peers = DatagramPeers(conn, {1})
    assert peers.datagram(heartbeat(sysid=9), STRANGER) == []  # not the vehicle's system: no pin
    assert len(peers.datagram(heartbeat(), VEHICLE)) == 1  # the vehicle: pinned, sent to only
    assert peers.connected and conn.clients == {VEHICLE} and peers.owner == {1: VEHICLE}
    assert peers.datagram(heartbeat(custom_mode=0), STRANGER) == []  # a spoofed STABILIZE from elsewhere
    assert len(peers.datagram(heartbeat(sysid=1, compid=154), VEHICLE)) == 1  # the vehicle's gimbal passes
    assert peers.stats["ignored_stranger_datagrams"] == 1 and peers.stats["ignored_foreign_frames"] == 1


def test_with_no_wanted_ids_each_system_keeps_its_first_peer_up_to_a_bound():
    conn = Conn()
    peers = DatagramPeers(conn, None, max_peers=2)
    gcs, pilot = ("127.0.0.1", 50001), ("127.0.0.1", 50002)
    assert peers.datagram(heartbeat(sysid=255), gcs) and peers.datagram(heartbeat(sysid=254), pilot)
    assert conn.clients == {gcs, pilot} and not peers.connected  # a vehicle serves its ground stations
    assert peers.datagram(heartbeat(sysid=255), STRANGER) == []  # 255 is gcs's
    assert peers.datagram(heartbeat(sysid=77), STRANGER) == []  # no room left
    assert peers.stats["ignored_stranger_datagrams"] == 2


def test_with_signing_unsigned_and_wrongly_signed_frames_are_refused(tmp_path):
    key = signing_key("passphrase:apf")
    conn = Conn()
    conn.mav.signing.secret_key, conn.mav.signing.sign_outgoing = key, True
    peers = DatagramPeers(conn, {1})

    def signed(k, ts):
        enc = m2.MAVLink(None, 1, 1)
        enc.signing.secret_key, enc.signing.sign_outgoing, enc.signing.timestamp = k, True, ts
        return enc.heartbeat_encode(2, 3, 1, 4, 4).pack(enc)

    assert peers.datagram(heartbeat(), VEHICLE) == []
    # a forged frame carrying the real stream's next timestamp: refused, and it must not make the
    # real frame of that timestamp "too old" (pymavlink alone records it before checking)
    assert peers.datagram(signed(signing_key("passphrase:other"), 1 << 40), VEHICLE) == []
    assert len(peers.datagram(signed(key, 1 << 40), VEHICLE)) == 1
    assert peers.stats["rejected_signature"] == 2 and peers.stats["rejected_signature_from_1"] == 2
    (tmp_path / "hex").write_text(key.hex() + "\n")
    (tmp_path / "raw").write_bytes(key)
    assert signing_key(str(tmp_path / "hex")) == signing_key(str(tmp_path / "raw")) == key


def test_a_signed_heartbeat_read_without_a_key_is_known_to_be_signed():
    from pymavlink.dialects.v10 import ardupilotmega as m1

    from apf_gcs.mavlink.decode import decode

    def read(frame: bytes, parser):
        return decode(parser.parse_buffer(frame)[0])

    enc = m2.MAVLink(None, 1, 1)
    enc.signing.secret_key, enc.signing.sign_outgoing = signing_key("passphrase:apf"), True
    signed = enc.heartbeat_encode(2, 3, 1, 4, 4).pack(enc)
    assert read(signed, m2.MAVLink(None, 255, 190)).signed  # no key here: read, its signature unchecked
    assert not read(heartbeat(), m2.MAVLink(None, 255, 190)).signed
    v1 = m1.MAVLink(None, 1, 1)
    v1.seq = 1
    frame = v1.heartbeat_encode(2, 3, 1, 4, 4).pack(v1)
    assert frame[2] & 1  # (byte 2 of a MAVLink 1 frame is its sequence: here odd, as a flag would be)
    assert not read(frame, m2.MAVLink(None, 255, 190)).signed
