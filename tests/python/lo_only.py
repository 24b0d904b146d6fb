"""Cyclone DDS on loopback only, for every peer in this folder: no
multicast, unicast discovery to 127.0.0.1. Import it before cyclonedds
(the library reads CYCLONEDDS_URI when it is first loaded)."""

import os

os.environ["CYCLONEDDS_URI"] = """<CycloneDDS><Domain Id="any">
  <General><Interfaces><NetworkInterface name="lo"/></Interfaces>
    <AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
    <Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"""
