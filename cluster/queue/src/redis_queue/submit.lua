-- Queues jobs of one session. A job's key is (session, object): a newer job
-- for a queued object replaces it, priority and payload alike. A job whose
-- very generation a worker holds under a live lease is not queued again (a
-- gateway resubmitting what a restarted Redis may have lost would otherwise
-- have it rendered, and delivered, twice).
-- ARGV: prefix, session, gateway lease ms, then (object, priority, generation, payload)...
local P, s = ARGV[1], ARGV[2]
local q = P .. 'q:' .. s
local gateway = math.floor(tonumber(s) / 4294967296)
redis.call('SET', P .. 'gateway:' .. gateway, 1, 'PX', ARGV[3])
redis.call('SADD', P .. 'live', s)
local n = 0
local function held(id, generation)
  local lease = redis.call('HGET', P .. 'leased', id)
  return lease and redis.call('HGET', P .. 'leasedgen', lease) == generation
end
for i = 4, #ARGV, 4 do
  local id = s .. ':' .. ARGV[i]
  if not held(id, ARGV[i + 2]) then
    if redis.call('ZADD', q, ARGV[i + 1], ARGV[i]) == 0 then
      redis.call('HINCRBY', P .. 'stats', 'superseded', 1)
    end
    redis.call('HSET', P .. 'job', id, ARGV[i + 3])
    redis.call('HSET', P .. 'jobgen', id, ARGV[i + 2])
    n = n + 1
  end
end
if n == 0 then return 0 end
redis.call('HINCRBY', P .. 'stats', 'submitted', n)
if redis.call('SADD', P .. 'ringset', s) == 1 then
  redis.call('RPUSH', P .. 'ring', s)
end
-- One wake-up per job, for workers blocked in BLPOP; bounded.
for _ = 1, math.min(n, 64) do redis.call('LPUSH', P .. 'wake', 1) end
redis.call('LTRIM', P .. 'wake', 0, 63)
return n
