//! Packing particles into a PointCloud2 (x, y, z and optional float32
//! fields, little endian, unorganised). Pure.

use super::msgs::PointCloud2Fast;
use nalgebra::Vector3;
use ros2_interfaces_jazzy_serde::sensor_msgs::msg::PointField;
use ros2_interfaces_jazzy_serde::std_msgs::msg::Header;

/// An extra per-point field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloudField {
    /// |v| [m/s].
    Speed,
    /// ρ [kg/m³].
    Density,
}

impl CloudField {
    pub fn parse(s: &str) -> Option<CloudField> {
        match s {
            "speed" => Some(CloudField::Speed),
            "density" => Some(CloudField::Density),
            _ => None,
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            CloudField::Speed => "speed",
            CloudField::Density => "density",
        }
    }
}

/// Packs `pos` (and, per `extra`, speeds from `vel` and `density`).
pub fn pack_cloud(
    header: Header,
    pos: &[Vector3<f64>],
    vel: &[Vector3<f64>],
    density: &[f64],
    extra: &[CloudField],
) -> PointCloud2Fast {
    let names = ["x", "y", "z"]
        .into_iter()
        .chain(extra.iter().map(|f| f.name()));
    let fields: Vec<PointField> = names
        .enumerate()
        .map(|(i, name)| PointField {
            name: name.to_string(),
            offset: 4 * i as u32,
            datatype: PointField::FLOAT32,
            count: 1,
        })
        .collect();
    let point_step = 4 * fields.len() as u32;
    let n = pos.len();
    let mut data = Vec::with_capacity(n * point_step as usize);
    for i in 0..n {
        for a in 0..3 {
            data.extend_from_slice(&(pos[i][a] as f32).to_le_bytes());
        }
        for f in extra {
            let v = match f {
                CloudField::Speed => vel.get(i).map(|v| v.norm()).unwrap_or(0.0),
                CloudField::Density => density.get(i).copied().unwrap_or(0.0),
            };
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    PointCloud2Fast {
        header,
        height: 1,
        width: n as u32,
        fields,
        is_bigendian: false,
        point_step,
        row_step: point_step * n as u32,
        data,
        is_dense: true,
    }
}

/// Reads float32 field `name` of point `i` back (for tests and peers).
pub fn read_field(cloud: &PointCloud2Fast, i: usize, name: &str) -> Option<f32> {
    let f = cloud.fields.iter().find(|f| f.name == name)?;
    let at = i * cloud.point_step as usize + f.offset as usize;
    let b = cloud.data.get(at..at + 4)?;
    Some(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_and_values() {
        let pos = vec![Vector3::new(1.0, 2.0, 3.0), Vector3::new(-1.0, 0.5, 0.25)];
        let vel = vec![Vector3::new(3.0, 4.0, 0.0), Vector3::zeros()];
        let rho = vec![1000.0, 990.0];
        let c = pack_cloud(
            Header::default(),
            &pos,
            &vel,
            &rho,
            &[CloudField::Speed, CloudField::Density],
        );
        assert_eq!(
            (c.height, c.width, c.point_step, c.row_step),
            (1, 2, 20, 40)
        );
        assert_eq!(c.data.len(), 40);
        let names: Vec<&str> = c.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "y", "z", "speed", "density"]);
        assert!(c
            .fields
            .iter()
            .enumerate()
            .all(|(i, f)| f.offset == 4 * i as u32 && f.datatype == 7 && f.count == 1));
        assert_eq!(read_field(&c, 1, "x"), Some(-1.0));
        assert_eq!(read_field(&c, 1, "z"), Some(0.25));
        assert_eq!(read_field(&c, 0, "speed"), Some(5.0));
        assert_eq!(read_field(&c, 1, "density"), Some(990.0));
        assert!(!c.is_bigendian && c.is_dense);
        let c = pack_cloud(Header::default(), &pos, &vel, &rho, &[]);
        assert_eq!(c.point_step, 12);
        assert_eq!(read_field(&c, 0, "speed"), None);
    }

    /// The serde_bytes twin encodes exactly like the generated struct.
    #[test]
    fn same_cdr_as_generated_struct() {
        use ros2_interfaces_jazzy_serde::sensor_msgs::msg::PointCloud2;
        let pos = vec![Vector3::new(1.0, 2.0, 3.0); 3];
        let c = pack_cloud(
            Header {
                frame_id: "world".into(),
                ..Default::default()
            },
            &pos,
            &[],
            &[],
            &[],
        );
        let g = PointCloud2 {
            header: c.header.clone(),
            height: c.height,
            width: c.width,
            fields: c.fields.clone(),
            is_bigendian: c.is_bigendian,
            point_step: c.point_step,
            row_step: c.row_step,
            data: c.data.clone(),
            is_dense: c.is_dense,
        };
        assert_eq!(crate::ros::node::cdr_le(&c), crate::ros::node::cdr_le(&g));
    }
}
