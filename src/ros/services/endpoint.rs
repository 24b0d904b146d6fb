//! One service on plain rustdds: a reader of `rq/<service>Request` that
//! keeps each payload's bytes, its encoding and its sample info, and a
//! writer of `rq/<service>Reply` that sends prepared payloads with or
//! without `related_sample_identity`. The form of each request and of its
//! reply is [`super::wire`]'s.

use anyhow::anyhow;
use rustdds::no_key::{self, DataReader, DataWriter};
use rustdds::rpc::SampleIdentity;
use rustdds::{
    bytes::Bytes, policy, DomainParticipant, Publisher, QosPolicies, QosPolicyBuilder,
    RepresentationIdentifier, Subscriber, Timestamp, TopicKind, WriteOptionsBuilder,
};
use serde::Serialize;

use super::wire::{self, Body, Identity, Meta, Refused};

/// A payload as it came or goes: CDR bytes after the encapsulation header.
#[derive(Debug, Clone)]
pub struct Raw {
    pub bytes: Bytes,
    pub encoding: RepresentationIdentifier,
}

/// Reads any payload as [`Raw`]; the decoding is [`wire::classify`]'s.
pub struct RawAdapter;

const ENCODINGS: [RepresentationIdentifier; 6] = [
    RepresentationIdentifier::CDR_LE,
    RepresentationIdentifier::CDR_BE,
    RepresentationIdentifier::PL_CDR_LE,
    RepresentationIdentifier::PL_CDR_BE,
    RepresentationIdentifier::CDR2_LE,
    RepresentationIdentifier::CDR2_BE,
];

#[derive(Debug, thiserror::Error)]
#[error("raw payloads never fail")]
pub struct NoError;

impl no_key::DeserializerAdapter<Raw> for RawAdapter {
    type Error = NoError;
    type Decoded = Raw;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &ENCODINGS
    }
    fn transform_decoded(decoded: Raw) -> Raw {
        decoded
    }
}

#[derive(Clone)]
pub struct RawDecoder;

impl<'de> no_key::Decode<'de, Raw> for RawDecoder {
    type Error = NoError;
    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<Raw, NoError> {
        Ok(Raw {
            bytes: Bytes::copy_from_slice(input_bytes),
            encoding,
        })
    }
}

impl no_key::DefaultDecoder<Raw> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl no_key::SerializerAdapter<Raw> for RawAdapter {
    type Error = NoError;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &Raw) -> Result<Bytes, NoError> {
        Ok(value.bytes.clone())
    }
}

/// rmw's `rmw_qos_profile_services_default`: reliable, volatile, keep
/// last 10.
pub fn service_qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(policy::Reliability::Reliable {
            max_blocking_time: rustdds::Duration::from_millis(100),
        })
        .durability(policy::Durability::Volatile)
        .history(policy::History::KeepLast { depth: 10 })
        .build()
}

/// The DDS names of service `service` (an absolute ROS name, `/ns/node/srv`)
/// of type `pkg/srv/ty`: (request topic, reply topic, request type, reply type).
pub fn dds_names(service: &str, pkg: &str, ty: &str) -> [String; 4] {
    [
        format!("rq{service}Request"),
        format!("rr{service}Reply"),
        format!("{pkg}::srv::dds_::{ty}_Request_"),
        format!("{pkg}::srv::dds_::{ty}_Response_"),
    ]
}

/// A request taken from the reader.
pub enum Taken<B> {
    Request(Identity, B),
    Refused(Refused),
}

pub struct RawServer {
    pub name: String,
    reader: DataReader<Raw, RawAdapter>,
    writer: DataWriter<Raw, RawAdapter>,
}

impl RawServer {
    /// Service `service` (absolute ROS name) of type `pkg/srv/ty`.
    pub fn new(
        dp: &DomainParticipant,
        sub: &Subscriber,
        publ: &Publisher,
        service: &str,
        (pkg, ty): (&str, &str),
    ) -> anyhow::Result<RawServer> {
        let [rq, rr, rq_ty, rr_ty] = dds_names(service, pkg, ty);
        let qos = service_qos();
        let err = |what: &str, e: &dyn std::fmt::Debug| anyhow!("service {service}: {what}: {e:?}");
        let rq_topic = dp
            .create_topic(rq, rq_ty, &qos, TopicKind::NoKey)
            .map_err(|e| err("request topic", &e))?;
        let rr_topic = dp
            .create_topic(rr, rr_ty, &qos, TopicKind::NoKey)
            .map_err(|e| err("reply topic", &e))?;
        let reader = sub
            .create_datareader_no_key::<Raw, RawAdapter>(&rq_topic, Some(qos.clone()))
            .map_err(|e| err("request reader", &e))?;
        let writer = publ
            .create_datawriter_no_key::<Raw, RawAdapter>(&rr_topic, Some(qos))
            .map_err(|e| err("reply writer", &e))?;
        Ok(RawServer {
            name: service.to_string(),
            reader,
            writer,
        })
    }

    /// The next request, decoded in the form it came in; None when there
    /// is none waiting.
    pub fn take<B: Body>(&mut self) -> Option<Taken<B>> {
        let sample = match self.reader.take_next_sample() {
            Ok(Some(s)) => s,
            Ok(None) => return None,
            Err(e) => {
                log::debug!("{}: read: {e:?}", self.name);
                return None;
            }
        };
        let info = sample.sample_info();
        let meta = Meta {
            sample: info.sample_identity(),
            related: info.related_sample_identity(),
        };
        let raw = sample.value();
        Some(match wire::classify::<B>(&raw.bytes, raw.encoding, &meta) {
            Ok((id, b)) => Taken::Request(id, b),
            Err(r) => Taken::Refused(r),
        })
    }

    /// Sends `reply` to the request `id`, in its form.
    pub fn reply<R: Serialize>(&self, id: &Identity, reply: &R) -> anyhow::Result<()> {
        let raw = Raw {
            bytes: Bytes::from(wire::reply_payload(id, reply)),
            encoding: RepresentationIdentifier::CDR_LE,
        };
        let mut opts = WriteOptionsBuilder::new().source_timestamp(Timestamp::now());
        if let Identity::FastDds(si) = id {
            opts = opts.related_sample_identity(SampleIdentity {
                writer_guid: si.writer_guid,
                sequence_number: si.sequence_number,
            });
        }
        self.writer
            .write_with_options(raw, opts.build())
            .map(|_| ())
            .map_err(|e| anyhow!("{}: reply: {e:?}", self.name))
    }
}
