-- wrk script: POST live batches (2 steps, 1 azimuth) to one session, each thread its own seq
-- range. wrk -t1 -c2 -d20s --latency -s server/probes/wrk_batches.lua URL/v1/sessions/SID/batches -- KEY
local n = 0
function setup(thread)
  n = n + 1
  thread:set("base", n * 1000000000)
end
function init(args)
  counter = base
  key = args[1]
end
request = function()
  counter = counter + 1
  local t = 1700000000 + (counter % 100000)
  local body = string.format('{"seq":%d,"steps":[{"t":%d.0},{"t":%d.5}],"azimuth":[{"t":%d.0,"azimuth_deg":90.0}]}', counter, t, t, t)
  return wrk.format("POST", nil, {["Content-Type"] = "application/json", ["Authorization"] = "Bearer " .. key}, body)
end
