//! The two wire forms of a ROS 2 service request and reply, and the choice
//! between them for each request that comes in.
//!
//! * **Fast DDS form** (rmw_fastrtps, ros2-client's "Enhanced" mapping):
//!   the CDR payload is the bare request or reply; the request's identity
//!   is its DDS sample identity (writer GUID and sequence number), which
//!   rmw_fastrtps also names in the `related_sample_identity` inline QoS
//!   of the request (with the GUID of its reply reader and an unknown
//!   sequence number). The reply carries the identity in its
//!   `related_sample_identity` inline QoS.
//! * **Cyclone form** (rmw_cyclonedds_cpp): the CDR payload starts with
//!   rmw_cyclonedds' `cdds_request_header_t` (`rmw_cyclonedds_cpp/src/
//!   serdata.hpp`: `{ uint64_t guid; int64_t seq; }`, written in the CDR
//!   stream before the message), 16 bytes, and the reply starts with the
//!   same 16 values; the client accepts only replies whose header echoes
//!   its request's.
//!
//! Both arrive on the same `rq/…Request` topic. [`classify`] decides per
//! request: the writer's inline QoS and its participant's vendor id (the
//! head of its GUID prefix) propose a form, the payload decides: the form
//! whose layout decodes the whole payload (up to the CDR end padding) wins,
//! the proposal only settles a payload that both layouts read. A payload
//! that neither reads is refused.

use rustdds::rpc::SampleIdentity;
use rustdds::{RepresentationIdentifier, SequenceNumber, GUID};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// RTPS vendor ids (the OMG's list): Eclipse Cyclone DDS.
pub const VENDOR_CYCLONE: [u8; 2] = [0x01, 0x10];
/// eProsima Fast DDS.
pub const VENDOR_FASTDDS: [u8; 2] = [0x01, 0x0f];

/// How a request came in, and so how it is answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    FastDds,
    Cyclone,
}

/// rmw_cyclonedds' `cdds_request_header_t` (serdata.hpp): the client's
/// identifier (its request writer's instance handle) and the request's
/// sequence number, in the payload's byte order, before the message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CddsHeader {
    pub guid: u64,
    pub seq: i64,
}

/// Its size on the wire: two 8-byte integers, so the message after it
/// keeps its CDR alignment.
pub const CDDS_HEADER_LEN: usize = 16;

/// What identifies a request to its client, echoed in the reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Identity {
    /// For the reply's `related_sample_identity`.
    FastDds(SampleIdentity),
    /// For the head of the reply's payload.
    Cyclone(CddsHeader),
}

impl Identity {
    pub fn form(&self) -> Form {
        match self {
            Identity::FastDds(_) => Form::FastDds,
            Identity::Cyclone(_) => Form::Cyclone,
        }
    }
}

/// What DDS says about a request besides its payload.
#[derive(Debug, Clone, Copy)]
pub struct Meta {
    /// The writer's GUID and the sample's sequence number.
    pub sample: SampleIdentity,
    /// The `related_sample_identity` inline QoS, if the writer sent one.
    pub related: Option<SampleIdentity>,
}

impl Meta {
    /// The vendor id at the head of the writer's GUID prefix (where RTPS
    /// 2.x, 8.2.4.2, recommends it and Cyclone DDS, Fast DDS and rustdds
    /// put it).
    pub fn vendor(&self) -> [u8; 2] {
        let b = self.sample.writer_guid.to_bytes();
        [b[0], b[1]]
    }

    /// The form the writer's metadata points at: Fast DDS writers attach
    /// the related sample identity, Cyclone writers do not; then the
    /// vendor.
    pub fn proposed(&self) -> Form {
        if self.related.is_some() {
            Form::FastDds
        } else if self.vendor() == VENDOR_CYCLONE {
            Form::Cyclone
        } else {
            Form::FastDds
        }
    }

    /// The identity rmw_fastrtps and ros2-client clients expect back: the
    /// related sample identity they sent, its unknown parts (rmw_fastrtps
    /// leaves the sequence number unknown) filled from the sample's own;
    /// the sample identity if they sent none.
    pub fn fastdds_identity(&self) -> SampleIdentity {
        match self.related {
            None => self.sample,
            Some(r) => SampleIdentity {
                writer_guid: if r.writer_guid == GUID::GUID_UNKNOWN {
                    self.sample.writer_guid
                } else {
                    r.writer_guid
                },
                sequence_number: if r.sequence_number == SequenceNumber::UNKNOWN {
                    self.sample.sequence_number
                } else {
                    r.sequence_number
                },
            },
        }
    }
}

/// Why a request was dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refused {
    /// Neither layout reads the payload (truncated, garbage, a bad header).
    Malformed { len: usize },
    /// Not plain CDR (XCDR2, parameter lists).
    Encoding(RepresentationIdentifier),
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refused::Malformed { len } => write!(
                f,
                "a payload of {len} bytes that neither the bare nor the cdds_request_header_t layout reads"
            ),
            Refused::Encoding(e) => write!(f, "an unsupported encoding {e:?}"),
        }
    }
}

/// A request body: decodes itself from the start of a CDR stream and says
/// how many bytes it took.
pub trait Body: Sized {
    fn decode(bytes: &[u8], enc: RepresentationIdentifier) -> Option<(Self, usize)>;
}

impl<T: DeserializeOwned> Body for T {
    fn decode(bytes: &[u8], enc: RepresentationIdentifier) -> Option<(Self, usize)> {
        rustdds::serialization::deserialize_from_cdr_with_rep_id::<T>(bytes, enc).ok()
    }
}

/// `bytes` is exactly one `B`: what is left after it is the CDR end
/// padding (fewer than 4 bytes).
fn exactly<B: Body>(bytes: &[u8], enc: RepresentationIdentifier) -> Option<B> {
    let (b, used) = B::decode(bytes, enc)?;
    (used <= bytes.len() && bytes.len() - used < 4).then_some(b)
}

fn is_cdr(enc: RepresentationIdentifier) -> bool {
    enc == RepresentationIdentifier::CDR_LE || enc == RepresentationIdentifier::CDR_BE
}

/// Decides the form of one request and decodes it; see the module text.
pub fn classify<B: Body>(
    payload: &[u8],
    enc: RepresentationIdentifier,
    meta: &Meta,
) -> Result<(Identity, B), Refused> {
    if !is_cdr(enc) {
        return Err(Refused::Encoding(enc));
    }
    let bare = || exactly::<B>(payload, enc);
    let cyclone = || {
        if payload.len() < CDDS_HEADER_LEN {
            return None;
        }
        let (h, used) = CddsHeader::decode(&payload[..CDDS_HEADER_LEN], enc)?;
        debug_assert_eq!(used, CDDS_HEADER_LEN);
        exactly::<B>(&payload[CDDS_HEADER_LEN..], enc).map(|b| (h, b))
    };
    let as_fast = |b| (Identity::FastDds(meta.fastdds_identity()), b);
    let as_cyclone = |(h, b)| (Identity::Cyclone(h), b);
    let malformed = Refused::Malformed { len: payload.len() };
    match meta.proposed() {
        Form::FastDds => bare()
            .map(as_fast)
            .or_else(|| cyclone().map(as_cyclone))
            .ok_or(malformed),
        Form::Cyclone => cyclone()
            .map(as_cyclone)
            .or_else(|| bare().map(as_fast))
            .ok_or(malformed),
    }
}

/// The payload of the reply to `id`: the echoed header in the Cyclone
/// form, then `reply`, little-endian CDR (without the encapsulation
/// header, which the writer adds).
pub fn reply_payload<R: Serialize>(id: &Identity, reply: &R) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    let le = RepresentationIdentifier::CDR_LE;
    if let Identity::Cyclone(h) = id {
        rustdds::serialization::to_writer_with_rep_id(&mut out, h, le)
            .expect("CDR of two integers");
    }
    // the body's alignment restarts after the 16-byte header
    let mut body = Vec::with_capacity(64);
    rustdds::serialization::to_writer_with_rep_id(&mut body, reply, le)
        .expect("CDR of a service reply");
    out.extend_from_slice(&body);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const LE: RepresentationIdentifier = RepresentationIdentifier::CDR_LE;
    const BE: RepresentationIdentifier = RepresentationIdentifier::CDR_BE;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Names {
        names: Vec<String>,
    }

    fn guid(vendor: [u8; 2]) -> GUID {
        let mut b = [7u8; 16];
        b[..2].copy_from_slice(&vendor);
        GUID::from_bytes(b)
    }

    fn meta(vendor: [u8; 2], related: Option<SampleIdentity>) -> Meta {
        Meta {
            sample: SampleIdentity {
                writer_guid: guid(vendor),
                sequence_number: SequenceNumber::from(41),
            },
            related,
        }
    }

    /// GetParameters_Request {names: ["dt"]}, bare, little-endian CDR:
    /// sequence length 1, string length 3 (with its NUL), "dt\0", one byte
    /// of end padding.
    const BARE: [u8; 12] = [1, 0, 0, 0, 3, 0, 0, 0, b'd', b't', 0, 0];

    /// The same after rmw_cyclonedds' cdds_request_header_t
    /// (rmw_cyclonedds_cpp/src/serdata.hpp: `uint64_t guid; int64_t seq;`),
    /// guid 0x1122334455667788, seq 5, little-endian.
    fn cyclone_form() -> Vec<u8> {
        let mut v = vec![0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11];
        v.extend_from_slice(&[5, 0, 0, 0, 0, 0, 0, 0]);
        v.extend_from_slice(&BARE);
        v
    }

    #[test]
    fn bare_request_is_fastdds_form_with_the_sample_identity() {
        for vendor in [VENDOR_CYCLONE, VENDOR_FASTDDS, [0x01, 0x12]] {
            let m = meta(vendor, None);
            let (id, b) = classify::<Names>(&BARE, LE, &m).unwrap();
            assert_eq!(b.names, ["dt"]);
            assert_eq!(id, Identity::FastDds(m.sample), "vendor {vendor:?}");
        }
    }

    #[test]
    fn header_request_is_cyclone_form_with_the_header_echoed() {
        let want = CddsHeader {
            guid: 0x1122_3344_5566_7788,
            seq: 5,
        };
        // a Cyclone writer, and (payload decides) any other writer
        for vendor in [VENDOR_CYCLONE, VENDOR_FASTDDS] {
            let (id, b) = classify::<Names>(&cyclone_form(), LE, &meta(vendor, None)).unwrap();
            assert_eq!(b.names, ["dt"]);
            assert_eq!(id, Identity::Cyclone(want));
        }
        // the reply starts with the same 16 bytes, then the bare reply
        let reply = reply_payload(&Identity::Cyclone(want), &Names { names: vec![] });
        assert_eq!(&reply[..16], &cyclone_form()[..16]);
        assert_eq!(&reply[16..], &[0, 0, 0, 0]);
        assert_eq!(
            reply_payload(&Identity::FastDds(meta(VENDOR_FASTDDS, None).sample), &7u32),
            [7, 0, 0, 0]
        );
    }

    #[test]
    fn big_endian_header_reads_the_same_values() {
        let mut v = vec![0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88];
        v.extend_from_slice(&[0, 0, 0, 0, 0, 0, 0, 5]);
        v.extend_from_slice(&[0, 0, 0, 1, 0, 0, 0, 3, b'd', b't', 0, 0]);
        let (id, b) = classify::<Names>(&v, BE, &meta(VENDOR_CYCLONE, None)).unwrap();
        assert_eq!(b.names, ["dt"]);
        assert_eq!(
            id,
            Identity::Cyclone(CddsHeader {
                guid: 0x1122_3344_5566_7788,
                seq: 5
            })
        );
    }

    /// rmw_fastrtps sends its reply reader's GUID with an unknown sequence
    /// number; the reply names that reader and the request's number.
    #[test]
    fn related_identity_is_echoed_with_unknown_parts_filled() {
        let reader = guid([0x01, 0x0f]);
        let m = meta(
            VENDOR_FASTDDS,
            Some(SampleIdentity {
                writer_guid: reader,
                sequence_number: SequenceNumber::UNKNOWN,
            }),
        );
        let (id, _) = classify::<Names>(&BARE, LE, &m).unwrap();
        assert_eq!(
            id,
            Identity::FastDds(SampleIdentity {
                writer_guid: reader,
                sequence_number: SequenceNumber::from(41)
            })
        );
    }

    #[test]
    fn truncated_or_garbage_requests_are_refused() {
        let m = meta(VENDOR_CYCLONE, None);
        let full = cyclone_form();
        // every truncation of either form, and trailing garbage
        // (the last cut keeps all but the end padding, which is valid)
        for cut in 0..full.len() - 1 {
            let r = classify::<Names>(&full[..cut], LE, &m);
            assert!(r.is_err(), "cut {cut}: {r:?}");
        }
        for cut in 0..BARE.len() - 1 {
            assert!(
                classify::<Names>(&BARE[..cut], LE, &m).is_err(),
                "cut {cut}"
            );
        }
        let mut long = BARE.to_vec();
        long.extend_from_slice(&[9, 9, 9, 9]);
        assert_eq!(
            classify::<Names>(&long, LE, &m).unwrap_err(),
            Refused::Malformed { len: 16 }
        );
        // a header whose message is not there: refused, not read as bare
        let mut bad = full[..16].to_vec();
        bad.extend_from_slice(&[0xff, 0xff, 0xff, 0x7f]);
        assert!(classify::<Names>(&bad, LE, &m).is_err());
        assert_eq!(
            classify::<Names>(&BARE, RepresentationIdentifier::PL_CDR_LE, &m).unwrap_err(),
            Refused::Encoding(RepresentationIdentifier::PL_CDR_LE)
        );
    }
}
