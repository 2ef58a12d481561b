//! Each channel's role (by its configured topic, else its schema name) and decoder, found
//! once per channel: a `[topics]` key naming a channel of the wrong schema, two channels that
//! could have one role, or a px4 schema that cannot be used, is an error.

use std::sync::Arc;

use crate::decode::ChannelDecoder;
use crate::samples::Role;
use crate::stream::SampleStream;
use crate::{ReadError, Result, RoleProblem};

impl SampleStream {
    /// The channel's role and decoder (found once per channel); a px4 schema that cannot be
    /// used is an error.
    pub(super) fn role_of(
        &mut self,
        ch: &mcap::Channel<'static>,
    ) -> Result<Option<(Role, Arc<ChannelDecoder>)>> {
        if let Some(r) = self.roles.get(&ch.id) {
            return Ok(r.clone());
        }
        let written = ch.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("");
        let schema_name = &*crate::samples::ros2_schema_name(written);
        let role = self.finder.assign(&ch.topic, schema_name);
        if let Some(r) =
            role.filter(|r| !schema_name.is_empty() && !r.schemas().contains(&schema_name))
        {
            return Err(ReadError::Roles {
                path: self.path(),
                problem: Box::new(RoleProblem::TopicSchema {
                    key: r.topics_key().unwrap_or_default(),
                    topic: ch.topic.clone(),
                    schema: written.to_string(),
                    what: r.what(),
                    expected: r.schemas().join(" or "),
                }),
            });
        }
        if let Some(r) = self.finder.rival() {
            return Err(ReadError::Roles {
                path: self.path(),
                problem: Box::new(RoleProblem::Ambiguous {
                    what: r.role.what(),
                    first: r.first.0.clone(),
                    first_schema: r.first.1.clone(),
                    second: r.second.0.clone(),
                    second_schema: r.second.1.clone(),
                    key: r.role.topics_key().unwrap_or_default(),
                }),
            });
        }
        let st = self.stats.entry(ch.topic.clone()).or_default();
        st.role = role;
        st.schema = written.to_string();
        let with_decoder = match role {
            Some(role) => {
                let decoder =
                    ChannelDecoder::for_schema(ch.schema.as_deref()).map_err(|source| {
                        ReadError::Schema {
                            path: self.path(),
                            topic: ch.topic.clone(),
                            source: Box::new(source),
                        }
                    })?;
                Some((role, Arc::new(decoder)))
            }
            None => None,
        };
        self.roles.insert(ch.id, with_decoder.clone());
        Ok(with_decoder)
    }
}
