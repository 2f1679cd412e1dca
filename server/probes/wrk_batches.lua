-- wrk script: live batch POSTs with a distinct (session, seq) per request, the same
-- one-second batch as krok-load (2 steps, 10 azimuth readings, 1 pressure, 1 GNSS fix).
--
--   wrk -t2 -c32 -d20s --latency -s server/probes/wrk_batches.lua http://127.0.0.1:PORT -- KEY SID1,SID2,...
--
-- server/probes/wrk_batches.sh starts a server, makes the tenant, key and sessions, and
-- runs this. Requests go round the sessions; thread `tid` of `n` posts seqs tid, tid+n, ...
-- to each session, so no two requests share a seq (every POST is a new batch, none a
-- replay) and each session stays far inside its byte and step caps.

local threads = {}
local next_id = 0

function setup(thread)
  thread:set("tid", next_id)
  next_id = next_id + 1
  table.insert(threads, thread)
end

local key, sessions, k, nthreads

function init(args)
  key = args[1]
  sessions = {}
  for s in string.gmatch(args[2] or "", "[^,]+") do
    table.insert(sessions, s)
  end
  assert(key and #sessions > 0, "usage: ... -- KEY SID1,SID2,...")
  nthreads = tonumber(args[3] or "2")
  k = 0
end

local function batch(seq)
  local t = 1700000000 + seq
  local az = {}
  for i = 0, 9 do
    az[#az + 1] = string.format('{"t":%.1f,"azimuth_deg":%.1f}', t + i * 0.1, 40 + seq % 90)
  end
  return string.format(
    '{"seq":%d,"steps":[{"t":%.1f,"length_m":0.7},{"t":%.1f,"length_m":0.7}],"azimuth":[%s],' ..
      '"pressure":[{"t":%d,"hpa":985.12}],"gnss":[{"t":%d,"lat":49.2,"lon":16.6,"accuracy_m":5.0,"provider":"gps"}]}',
    seq, t + 0.1, t + 0.6, table.concat(az, ","), t, t)
end

function request()
  local n = #sessions
  local sid = sessions[(k % n) + 1]
  local seq = math.floor(k / n) * nthreads + tid
  k = k + 1
  return wrk.format("POST", "/v1/sessions/" .. sid .. "/batches",
    { ["Authorization"] = "Bearer " .. key, ["Content-Type"] = "application/json" }, batch(seq))
end
