//! The study's store: one SQLite file (`study.sqlite` in the output folder), in WAL mode so
//! a reader (the report, `sqlite3 study.sqlite`) can look while the search writes.
//!
//! # Schema
//! ```sql
//! -- What the study was asked: format, method, seed, search_seed, patience, space (the
//! -- TOML), split, trials (each trial's name, length and hash, by split), iterations.
//! CREATE TABLE study (key TEXT PRIMARY KEY, value TEXT NOT NULL);
//! -- One row per training run: a configuration at a budget.
//! CREATE TABLE trials (
//!   id INTEGER PRIMARY KEY,      -- order of scheduling
//!   iteration INTEGER NOT NULL,  -- Hyperband bracket, from 0
//!   stage INTEGER NOT NULL,      -- successive-halving stage in the bracket, from 0
//!   config_id INTEGER NOT NULL,  -- the configuration, the same through its stages
//!   epochs INTEGER NOT NULL,     -- the budget
//!   config TEXT NOT NULL,        -- JSON: hidden, input_len, output_len, step, dropout, learning_rate
//!   vector TEXT NOT NULL,        -- JSON: the point of the unit cube the model saw
//!   origin TEXT NOT NULL,        -- 'model', 'random' or 'promoted'
//!   status TEXT NOT NULL,        -- 'running', 'done' or 'failed'
//!   val_loss REAL, val_r2 REAL,  -- best validation MSE (normalised units) and its R^2
//!   epochs_run INTEGER, best_epoch INTEGER, train_seconds REAL,
//!   started REAL NOT NULL,       -- wall seconds of the study (all sessions) at start
//!   finished REAL,               -- ... and at the end
//!   error TEXT,                  -- why a failed run failed
//!   model TEXT,                  -- the trained model file (JSON) of a full-budget run
//!   UNIQUE (iteration, stage, config_id));
//! -- Where each configuration's latest run in an iteration is (its checkpoint, or its
//! -- early-stopped outcome: `Objective::restore`'s bytes), saved every so often while it
//! -- trains and when it ends; an iteration's rows go once the next iteration starts.
//! CREATE TABLE runs (
//!   iteration INTEGER NOT NULL, config_id INTEGER NOT NULL, epochs INTEGER NOT NULL,
//!   data BLOB NOT NULL, PRIMARY KEY (iteration, config_id));
//! ```
//! A finished trial is one committed transaction: kill -9 loses only the rows still
//! `running`, which a resumed study runs again, going on from their saved run.

use std::path::{Path, PathBuf};

use rusqlite::{Connection, OpenFlags, OptionalExtension, params};

use super::space::Config;

/// Why the study's store failed.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    /// SQLite refused.
    #[error("study {}: {source}", path.display())]
    Sqlite {
        /// The database file.
        path: PathBuf,
        /// SQLite's reason.
        source: rusqlite::Error,
    },
    /// A stored row does not parse.
    #[error("study {}: trial {id}: {what}", path.display())]
    Corrupt {
        /// The database file.
        path: PathBuf,
        /// The trial's id.
        id: i64,
        /// What is wrong.
        what: String,
    },
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Started, not finished (a killed study leaves these).
    Running,
    /// Finished with a validation loss.
    Done,
    /// Training failed (diverged): the loss counts as infinite.
    Failed,
}

impl Status {
    /// The stored name: `running`, `done` or `failed`.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Running => "running",
            Status::Done => "done",
            Status::Failed => "failed",
        }
    }

    fn parse(s: &str) -> Option<Status> {
        match s {
            "running" => Some(Status::Running),
            "done" => Some(Status::Done),
            "failed" => Some(Status::Failed),
            _ => None,
        }
    }
}

/// Where a trial's configuration came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Proposed by BOHB's density model.
    Model,
    /// Drawn uniformly.
    Random,
    /// Promoted from the bracket's previous stage.
    Promoted,
}

impl Origin {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            Origin::Model => "model",
            Origin::Random => "random",
            Origin::Promoted => "promoted",
        }
    }

    fn parse(s: &str) -> Option<Origin> {
        match s {
            "model" => Some(Origin::Model),
            "random" => Some(Origin::Random),
            "promoted" => Some(Origin::Promoted),
            _ => None,
        }
    }
}

/// Where a trial sits in the schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Slot {
    /// Hyperband iteration (bracket), from 0.
    pub iteration: usize,
    /// Successive-halving stage, from 0.
    pub stage: usize,
    /// The configuration's number in the study.
    pub config_id: usize,
}

/// One stored trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialRow {
    /// Scheduling order.
    pub id: i64,
    /// Its place in the schedule.
    pub slot: Slot,
    /// Epochs of its budget.
    pub epochs: usize,
    /// The configuration.
    pub config: Config,
    /// Its unit-cube point.
    pub vector: Vec<f64>,
    /// Where it came from.
    pub origin: Origin,
    /// How it ended.
    pub status: Status,
    /// Best validation loss.
    pub val_loss: Option<f64>,
    /// Validation R^2 at the best epoch.
    pub val_r2: Option<f64>,
    /// Epochs run (early stopping may end a run before its budget).
    pub epochs_run: Option<usize>,
    /// Epoch whose parameters were kept.
    pub best_epoch: Option<usize>,
    /// Seconds of training.
    pub train_seconds: Option<f64>,
    /// Study wall time at start, s.
    pub started: f64,
    /// Study wall time at the end, s.
    pub finished: Option<f64>,
    /// Why it failed.
    pub error: Option<String>,
}

impl TrialRow {
    /// The loss the search ranks by: the validation loss, infinite for a failed run.
    pub fn loss(&self) -> f64 {
        match self.status {
            Status::Done => self.val_loss.unwrap_or(f64::INFINITY),
            _ => f64::INFINITY,
        }
    }
}

/// An open study.
pub struct Db {
    conn: Connection,
    path: PathBuf,
}

/// How long a statement waits for another connection's lock before failing.
const BUSY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS study (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
  id INTEGER PRIMARY KEY,
  iteration INTEGER NOT NULL,
  stage INTEGER NOT NULL,
  config_id INTEGER NOT NULL,
  epochs INTEGER NOT NULL,
  config TEXT NOT NULL,
  vector TEXT NOT NULL,
  origin TEXT NOT NULL,
  status TEXT NOT NULL,
  val_loss REAL, val_r2 REAL,
  epochs_run INTEGER, best_epoch INTEGER, train_seconds REAL,
  started REAL NOT NULL,
  finished REAL,
  error TEXT,
  model TEXT,
  UNIQUE (iteration, stage, config_id));
CREATE TABLE IF NOT EXISTS runs (
  iteration INTEGER NOT NULL,
  config_id INTEGER NOT NULL,
  epochs INTEGER NOT NULL,
  data BLOB NOT NULL,
  PRIMARY KEY (iteration, config_id));
";

const COLUMNS: &str = "id, iteration, stage, config_id, epochs, config, vector, origin, status, \
     val_loss, val_r2, epochs_run, best_epoch, train_seconds, started, finished, error";

impl Db {
    /// Opens (creating if need be) the study at `path`, in WAL mode.
    pub fn open(path: &Path) -> Result<Db, DbError> {
        let err = |source| DbError::Sqlite {
            path: path.to_owned(),
            source,
        };
        let conn = Connection::open(path).map_err(err)?;
        // The timeout first: switching to WAL takes a lock a reader may hold for a moment.
        conn.busy_timeout(BUSY_TIMEOUT).map_err(err)?;
        // WAL: readers beside the writer. synchronous FULL: a committed trial survives a
        // process kill and a power cut; a commit per finished trial costs nothing here.
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(err)?;
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(err)?;
        conn.execute_batch(SCHEMA).map_err(err)?;
        Ok(Db {
            conn,
            path: path.to_owned(),
        })
    }

    /// Opens an existing study to read it (the report, `--compare`, a test watching a
    /// running study): no file is created and nothing is written. Not SQLite's read-only
    /// mode, which cannot open a WAL database whose writer has closed (its index is gone).
    pub fn open_existing(path: &Path) -> Result<Db, DbError> {
        let err = |source| DbError::Sqlite {
            path: path.to_owned(),
            source,
        };
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(err)?;
        conn.busy_timeout(BUSY_TIMEOUT).map_err(err)?;
        Ok(Db {
            conn,
            path: path.to_owned(),
        })
    }

    fn err(&self, source: rusqlite::Error) -> DbError {
        DbError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    /// A study setting, if stored.
    pub fn meta(&self, key: &str) -> Result<Option<String>, DbError> {
        self.conn
            .query_row("SELECT value FROM study WHERE key = ?1", [key], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Stores a study setting.
    pub fn set_meta(&self, key: &str, value: &str) -> Result<(), DbError> {
        self.conn
            .execute(
                "INSERT INTO study (key, value) VALUES (?1, ?2) \
                 ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                [key, value],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// Stores the study's settings in one transaction, so a kill while a study is created
    /// leaves all of them or none.
    pub fn set_meta_all(&mut self, pairs: &[(&str, String)]) -> Result<(), DbError> {
        let path = self.path.clone();
        let err = |source| DbError::Sqlite {
            path: path.clone(),
            source,
        };
        let tx = self.conn.transaction().map_err(err)?;
        for (k, v) in pairs {
            tx.execute(
                "INSERT INTO study (key, value) VALUES (?1, ?2) \
                 ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                [k, v.as_str()],
            )
            .map_err(err)?;
        }
        tx.commit().map_err(err)
    }

    /// Records that a trial started (replacing a `running` row a killed study left).
    pub fn start(
        &self,
        slot: Slot,
        epochs: usize,
        config: &Config,
        vector: &[f64],
        origin: Origin,
        started: f64,
    ) -> Result<(), DbError> {
        let config = serde_json::to_string(config).expect("a config serialises");
        let vector = serde_json::to_string(vector).expect("a vector serialises");
        self.conn
            .execute(
                "INSERT INTO trials (iteration, stage, config_id, epochs, config, vector, \
                 origin, status, started) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, 'running', ?8) \
                 ON CONFLICT(iteration, stage, config_id) DO UPDATE SET \
                 epochs = excluded.epochs, config = excluded.config, vector = excluded.vector, \
                 origin = excluded.origin, status = 'running', started = excluded.started",
                params![
                    slot.iteration as i64,
                    slot.stage as i64,
                    slot.config_id as i64,
                    epochs as i64,
                    config,
                    vector,
                    origin.as_str(),
                    started
                ],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// Records how a trial ended, in one transaction.
    #[allow(clippy::too_many_arguments)]
    pub fn finish(
        &self,
        slot: Slot,
        status: Status,
        val_loss: Option<f64>,
        val_r2: Option<f64>,
        epochs_run: usize,
        best_epoch: usize,
        train_seconds: f64,
        finished: f64,
        error: Option<&str>,
        model: Option<&str>,
    ) -> Result<(), DbError> {
        self.conn
            .execute(
                "UPDATE trials SET status = ?4, val_loss = ?5, val_r2 = ?6, epochs_run = ?7, \
                 best_epoch = ?8, train_seconds = ?9, finished = ?10, error = ?11, model = ?12 \
                 WHERE iteration = ?1 AND stage = ?2 AND config_id = ?3",
                params![
                    slot.iteration as i64,
                    slot.stage as i64,
                    slot.config_id as i64,
                    status.as_str(),
                    val_loss,
                    val_r2,
                    epochs_run as i64,
                    best_epoch as i64,
                    train_seconds,
                    finished,
                    error,
                    model
                ],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// Every trial, in scheduling order.
    pub fn trials(&self) -> Result<Vec<TrialRow>, DbError> {
        let mut stmt = self
            .conn
            .prepare(&format!("SELECT {COLUMNS} FROM trials ORDER BY id"))
            .map_err(|e| self.err(e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    [
                        r.get::<_, i64>(1)?,
                        r.get::<_, i64>(2)?,
                        r.get::<_, i64>(3)?,
                        r.get::<_, i64>(4)?,
                    ],
                    [
                        r.get::<_, String>(5)?,
                        r.get::<_, String>(6)?,
                        r.get::<_, String>(7)?,
                        r.get::<_, String>(8)?,
                    ],
                    [r.get::<_, Option<f64>>(9)?, r.get::<_, Option<f64>>(10)?],
                    [r.get::<_, Option<i64>>(11)?, r.get::<_, Option<i64>>(12)?],
                    [
                        r.get::<_, Option<f64>>(13)?,
                        Some(r.get::<_, f64>(14)?),
                        r.get::<_, Option<f64>>(15)?,
                    ],
                    r.get::<_, Option<String>>(16)?,
                ))
            })
            .map_err(|e| self.err(e))?;
        let mut out = Vec::new();
        for row in rows {
            let (id, ints, texts, fl, ep, times, error) = row.map_err(|e| self.err(e))?;
            let corrupt = |what: String| DbError::Corrupt {
                path: self.path.clone(),
                id,
                what,
            };
            let config: Config =
                serde_json::from_str(&texts[0]).map_err(|e| corrupt(format!("config: {e}")))?;
            let vector: Vec<f64> =
                serde_json::from_str(&texts[1]).map_err(|e| corrupt(format!("vector: {e}")))?;
            let origin = Origin::parse(&texts[2])
                .ok_or_else(|| corrupt(format!("origin {:?}", texts[2])))?;
            let status = Status::parse(&texts[3])
                .ok_or_else(|| corrupt(format!("status {:?}", texts[3])))?;
            let count =
                |v: i64, what: &str| usize::try_from(v).map_err(|_| corrupt(format!("{what} {v}")));
            out.push(TrialRow {
                id,
                slot: Slot {
                    iteration: count(ints[0], "iteration")?,
                    stage: count(ints[1], "stage")?,
                    config_id: count(ints[2], "config_id")?,
                },
                epochs: count(ints[3], "epochs")?,
                config,
                vector,
                origin,
                status,
                val_loss: fl[0],
                val_r2: fl[1],
                epochs_run: ep[0].map(|v| count(v, "epochs_run")).transpose()?,
                best_epoch: ep[1].map(|v| count(v, "best_epoch")).transpose()?,
                train_seconds: times[0],
                started: times[1].unwrap_or(0.0),
                finished: times[2],
                error,
            });
        }
        Ok(out)
    }

    /// Stores where configuration `config_id`'s latest run in `iteration` is, after
    /// `epochs` (replacing the one stored before).
    pub fn save_run(
        &self,
        iteration: usize,
        config_id: usize,
        epochs: usize,
        data: &[u8],
    ) -> Result<(), DbError> {
        self.conn
            .execute(
                "INSERT OR REPLACE INTO runs (iteration, config_id, epochs, data) \
                 VALUES (?1, ?2, ?3, ?4)",
                params![iteration as i64, config_id as i64, epochs as i64, data],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// The run [`Db::save_run`] stored last for `config_id` in `iteration`.
    pub fn saved_run(
        &self,
        iteration: usize,
        config_id: usize,
    ) -> Result<Option<Vec<u8>>, DbError> {
        self.conn
            .query_row(
                "SELECT data FROM runs WHERE iteration = ?1 AND config_id = ?2",
                params![iteration as i64, config_id as i64],
                |r| r.get::<_, Vec<u8>>(0),
            )
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Drops the runs of iterations before `iteration`: only an iteration's own stages go
    /// on from them.
    pub fn forget_runs_before(&self, iteration: usize) -> Result<(), DbError> {
        self.conn
            .execute(
                "DELETE FROM runs WHERE iteration < ?1",
                params![iteration as i64],
            )
            .map(|_| ())
            .map_err(|e| self.err(e))
    }

    /// The model file stored with a full-budget trial.
    pub fn model(&self, slot: Slot) -> Result<Option<String>, DbError> {
        self.conn
            .query_row(
                "SELECT model FROM trials WHERE iteration = ?1 AND stage = ?2 AND config_id = ?3",
                params![
                    slot.iteration as i64,
                    slot.stage as i64,
                    slot.config_id as i64
                ],
                |r| r.get::<_, Option<String>>(0),
            )
            .optional()
            .map(Option::flatten)
            .map_err(|e| self.err(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trial_round_trips_and_a_second_reader_sees_it_while_the_writer_is_open() {
        let dir = std::env::temp_dir().join(format!("tipguard-db-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("study.sqlite");
        let mut db = Db::open(&path).unwrap();
        db.set_meta_all(&[("method", "bohb".into()), ("seed", "1".into())])
            .unwrap();
        let slot = Slot {
            iteration: 0,
            stage: 1,
            config_id: 3,
        };
        let c = Config::paper();
        db.start(slot, 45, &c, &[0.5, 1.0], Origin::Promoted, 1.5)
            .unwrap();
        let reader = Db::open_existing(&path).unwrap();
        assert_eq!(reader.trials().unwrap()[0].status, Status::Running);
        // A killed study's running row is taken over by the resumed run's start.
        db.start(slot, 45, &c, &[0.5, 1.0], Origin::Promoted, 7.5)
            .unwrap();
        let rows = reader.trials().unwrap();
        assert_eq!((rows.len(), rows[0].started), (1, 7.5));
        db.finish(
            slot,
            Status::Done,
            Some(0.25),
            Some(0.8),
            40,
            30,
            12.0,
            14.0,
            None,
            Some("{}"),
        )
        .unwrap();
        let rows = reader.trials().unwrap();
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!(
            (r.slot, r.epochs, r.config, r.origin),
            (slot, 45, c, Origin::Promoted)
        );
        assert_eq!(
            (r.status, r.val_loss, r.epochs_run),
            (Status::Done, Some(0.25), Some(40))
        );
        assert_eq!(r.vector, [0.5, 1.0]);
        assert_eq!(reader.model(slot).unwrap().as_deref(), Some("{}"));
        assert_eq!(reader.meta("method").unwrap().as_deref(), Some("bohb"));
        assert_eq!(reader.meta("seed").unwrap().as_deref(), Some("1"));
        assert_eq!(reader.meta("space").unwrap(), None);
        assert!(Db::open_existing(&dir.join("absent.sqlite")).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
